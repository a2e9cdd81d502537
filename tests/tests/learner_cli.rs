//! The learner's commands as a user runs them: train-local, eval, bench-update, and bad
//! input (exit code 2, nothing overwritten).

use std::time::Duration;
use tests::{bin, run, texts};

const LIMIT: Duration = Duration::from_secs(300);

fn runs_dir(tag: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("learner-cli-{tag}-{}", std::process::id()))
}

fn train(runs: &std::path::Path, id: &str, extra: &[&str]) -> std::process::Output {
    let mut c = bin("learner");
    c.args([
        "train-local",
        "--config",
        "configs/pendulum/sac.toml",
        "--json",
        "--run-id",
        id,
    ])
    .args([
        "--set",
        "train.total_env_steps=600",
        "--set",
        "algo.gradient_steps=20",
    ])
    .args(["--set", "train.eval_episodes=2"])
    .arg("--set")
    .arg(format!("train.runs_dir=\"{}\"", runs.display()))
    .args(extra);
    run(c, LIMIT)
}

#[test]
fn train_local_then_eval_the_checkpoint() {
    let runs = runs_dir("ok");
    let out = train(&runs, "r1", &[]);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["env_steps"], 600);
    let dir = runs.join("r1");
    for f in [
        "config.toml",
        "episodes.csv",
        "updates.csv",
        "eval.csv",
        "checkpoint.safetensors",
        "report.json",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let mut c = bin("learner");
    c.args(["eval", "--episodes", "2", "--json", "--checkpoint"])
        .arg(dir.join("checkpoint.safetensors"));
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let eval: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(eval["mean_return"].as_f64().unwrap() < 0.0 && eval["success_rate"].is_number());

    // Charts of the run (twice: two runs of one method are one curve with a spread).
    let plots = runs.join("plots");
    let mut c = bin("learner");
    c.arg("plot").arg(&dir).arg(&dir).arg("--out").arg(&plots);
    let out = run(c, LIMIT);
    assert!(out.status.success(), "{}", texts(&out).1);
    for f in ["curves.png", "terms.png"] {
        let bytes = std::fs::read(plots.join(f)).expect(f);
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 10_000, "{f} has content");
    }

    // The same run id again: refused, and the first run's files are untouched.
    let before = std::fs::read(dir.join("episodes.csv")).unwrap();
    let out = train(&runs, "r1", &[]);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("exists and is not empty"));
    assert_eq!(std::fs::read(dir.join("episodes.csv")).unwrap(), before);

    // A checkpoint evaluated under another method's config: exit 2, naming the file.
    let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        cfg.replace("method = \"sac\"", "method = \"ebe_ac\""),
    )
    .unwrap();
    let mut c = bin("learner");
    c.args(["eval", "--checkpoint"])
        .arg(dir.join("checkpoint.safetensors"));
    let out = run(c, LIMIT);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("checkpoint.safetensors")
            && stderr.contains("another method or network layout"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&runs).ok();
}

#[test]
fn bad_learner_input_exits_2() {
    let runs = runs_dir("bad");
    for (set, needle) in [
        ("ebe.epsilon=1.5", "ebe.epsilon"),
        ("algo.batch_size=200000", "replay.capacity"),
        ("network.actor_hidden=[]", "network.actor_hidden"),
        ("algo.methd=\"sac\"", "unknown field `methd`"),
    ] {
        let out = train(&runs, "bad", &["--set", set]);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "{set}: {stderr}");
        assert!(stderr.contains(needle), "{set}: {stderr}");
        assert!(!runs.join("bad").exists(), "{set}: nothing was started");
    }
    let mut c = bin("learner");
    c.args(["eval", "--checkpoint", "/no/such/checkpoint.safetensors"]);
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("/no/such/config.toml"));
}

#[test]
fn bench_update_prints_json() {
    let mut c = bin("learner");
    c.args([
        "bench-update",
        "--method",
        "ebe_ac",
        "--steps",
        "5",
        "--warmup",
        "1",
        "--json",
    ]);
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(v["us_per_step"].as_f64().unwrap() > 0.0);
    assert_eq!(v["batch"], 256);
}

#[test]
fn non_finite_training_stops_and_broadcasts_nothing() {
    // An absurd learning rate blows the networks up within a few steps.
    let runs = runs_dir("nan");
    let out = train(&runs, "nan", &["--set", "algo.lr=1e30"]);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("non-finite") && stderr.contains("nothing is broadcast"),
        "{stderr}"
    );
    assert!(
        stderr.contains("the critic")
            || stderr.contains("the policy")
            || stderr.contains("weights of"),
        "names the network: {stderr}"
    );
    assert!(
        !runs.join("nan/checkpoint.safetensors").exists(),
        "no checkpoint of broken weights"
    );
    std::fs::remove_dir_all(&runs).ok();
}
