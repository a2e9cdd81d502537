//! The learner's commands as a user runs them: train-local, eval, bench-update, and bad
//! input (exit code 2, nothing overwritten).

use std::time::Duration;
use tests::{bin, run, texts};

const LIMIT: Duration = Duration::from_secs(300);

fn runs_dir(tag: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("learner-cli-{tag}-{}", std::process::id()))
}

fn train(runs: &std::path::Path, id: &str, extra: &[&str]) -> std::process::Output {
    train_with(runs, id, "configs/pendulum/sac.toml", extra)
}

fn train_with(
    runs: &std::path::Path,
    id: &str,
    config: &str,
    extra: &[&str],
) -> std::process::Output {
    let mut c = bin("learner");
    c.args(["train-local", "--config", config, "--json", "--run-id", id])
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
    let mut c = bin("lab");
    c.arg("plot").arg(&dir).arg(&dir).arg("--out").arg(&plots);
    let out = run(c, LIMIT);
    assert!(out.status.success(), "{}", texts(&out).1);
    for f in ["curves.png", "terms.png"] {
        let bytes = std::fs::read(plots.join(f)).expect(f);
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 10_000, "{f} has content");
    }
    assert!(
        !plots.join("mechanism.png").exists(),
        "SAC has no pi_z: no mechanism chart"
    );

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
    // Run ids: one rule (safe names, at most 64 characters) for every binary.
    let long = "x".repeat(65);
    for id in ["..", ".", "a/b", "a b", long.as_str()] {
        let out = train(&runs, id, &[]);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "{id:?}: {stderr}");
        assert!(stderr.contains("--run-id"), "{id:?}: {stderr}");
    }
    assert!(
        std::fs::read_dir(&runs).map_or(true, |mut d| d.next().is_none()),
        "nothing was written under {}",
        runs.display()
    );
    // A plot of a run without episodes, and a bad --set value: exit 2 naming them.
    std::fs::create_dir_all(runs.join("empty")).unwrap();
    std::fs::copy(
        tests::workspace_root().join("configs/pendulum/sac.toml"),
        runs.join("empty/config.toml"),
    )
    .unwrap();
    std::fs::write(runs.join("empty/episodes.csv"), "actor,episode\n").unwrap();
    let mut c = bin("lab");
    c.args(["plot", "--out"])
        .arg(runs.join("plots"))
        .arg(runs.join("empty"));
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("no episodes"), "{}", texts(&out).1);
    // train.runs_dir that is a file, or cannot be written: exit 2 naming it.
    let file = runs.join("a-file");
    std::fs::write(&file, "").unwrap();
    let out = train(&file, "r", &[]);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(
        texts(&out).1.contains("train.runs_dir"),
        "{}",
        texts(&out).1
    );
    let out = train(std::path::Path::new("/proc/no-runs-here"), "r", &[]);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("cannot create"), "{}", texts(&out).1);
    let out = train(&runs, "set", &["--set", "algo.lr=-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(texts(&out).1.contains("--set algo.lr"), "{}", texts(&out).1);
    let mut c = bin("learner");
    c.args(["eval", "--checkpoint", "/no/such/checkpoint.safetensors"]);
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(
        texts(&out)
            .1
            .contains("/no/such/checkpoint.safetensors: no such file"),
        "the missing checkpoint named, not its config: {}",
        texts(&out).1
    );
}

/// `learner bench-update ARGS --warmup 1 --json`: its JSON report.
fn bench_update(args: &[&str]) -> serde_json::Value {
    let mut c = bin("learner");
    c.arg("bench-update")
        .args(args)
        .args(["--warmup", "1", "--json"]);
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{args:?}: {stderr}");
    serde_json::from_str(stdout.trim()).unwrap()
}

#[test]
fn bench_update_prints_json() {
    let v = bench_update(&["--method", "ebe_ac", "--steps", "5"]);
    assert!(v["us_per_step"].as_f64().unwrap() > 0.0);
    assert_eq!((&v["batch"], &v["method"]), (&256.into(), &"ebe_ac".into()));
    // Without --method, a config's own method is timed, at its shapes.
    let v = bench_update(&[
        "--config",
        "configs/learnable/pick-and-lift/diayn.toml",
        "--steps",
        "2",
    ]);
    assert_eq!(v["method"], "diayn", "{v}");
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

#[test]
fn skipping_non_finite_blocks_never_broadcasts_them() {
    // With `skip`, each blown-up update block is dropped and the learner goes back to its
    // state before it; after max_skipped_blocks in a row it stops.
    let runs = runs_dir("skip");
    let skip = [
        "--set",
        "train.on_non_finite=\"skip\"",
        "--set",
        "algo.lr=1e30",
        "--set",
        "train.total_env_steps=1000",
    ];
    let mut strict = skip.to_vec();
    strict.extend(["--set", "train.max_skipped_blocks=1"]);
    let out = train(&runs, "skip", &strict);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("update block skipped") && stderr.contains("blocks in a row skipped"),
        "{stderr}"
    );
    assert!(!runs.join("skip/checkpoint.safetensors").exists());
    // Enough skips allowed: the run ends, every block skipped, the weights untouched.
    let mut more = skip.to_vec();
    more.extend(["--set", "train.max_skipped_blocks=100"]);
    let out = train(&runs, "skip2", &more);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["learner_steps"], 0, "{report}");
    assert!(report["skipped_blocks"].as_u64().unwrap() >= 1, "{report}");
    assert!(report["final_eval"]["mean_return"]
        .as_f64()
        .unwrap()
        .is_finite());
    std::fs::remove_dir_all(&runs).ok();
}

fn resume(run_dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut c = bin("learner");
    c.args(["train-local", "--json", "--resume"])
        .arg(run_dir)
        .args(extra);
    run(c, LIMIT)
}

#[test]
fn a_resumed_run_goes_on_exactly_where_its_checkpoint_stopped() {
    let runs = runs_dir("resume");
    // EBE-AC: two agents, temperatures, the epsilon schedule; a checkpoint every 2 episodes,
    // all kept.
    let sets = [
        "--set",
        "ebe.epsilon=[0.4, 0.3, 0.2, 0.1]",
        "--set",
        "train.checkpoint_every=2",
        "--set",
        "train.keep_checkpoints=100",
        "--set",
        "train.eval_every=3",
    ];
    let out = train_with(&runs, "full", "configs/pendulum/ebe_ac.toml", &sets);
    assert!(out.status.success(), "{}", texts(&out).1);
    let full = runs.join("full");
    let read = |d: &std::path::Path, f: &str| {
        std::fs::read(d.join(f)).unwrap_or_else(|e| panic!("{}/{f}: {e}", d.display()))
    };
    let last = String::from_utf8(read(&full, "checkpoints/latest")).unwrap();
    assert_eq!(
        last, "0000000003",
        "3 episodes of 200 steps: checkpoints at 2 and 3"
    );
    // The resumed learner's state equals the checkpoint: resuming the finished run saves
    // the loaded learner again, byte for byte the same.
    let before = read(&full, "checkpoint.safetensors");
    assert_eq!(
        before,
        read(&full, "checkpoints/0000000003/learner.safetensors")
    );
    let out = resume(&full, &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    assert_eq!(read(&full, "checkpoint.safetensors"), before);
    // A copy stopped at the checkpoint after episode 2 goes on to the same end: the same
    // episodes (reset and acting streams), updates (replay contents and stream, learner
    // noise, Adam, temperatures), evaluations and final weights.
    let part = runs.join("part");
    std::fs::create_dir_all(part.join("checkpoints")).unwrap();
    for f in ["config.toml", "episodes.csv", "updates.csv", "eval.csv"] {
        std::fs::copy(full.join(f), part.join(f)).unwrap();
    }
    let from = full.join("checkpoints/0000000002");
    let to = part.join("checkpoints/0000000002");
    std::fs::create_dir_all(&to).unwrap();
    for f in [
        "learner.safetensors",
        "replay.bin",
        "resume.json",
        "SHA256SUMS",
    ] {
        std::fs::copy(from.join(f), to.join(f)).unwrap();
    }
    std::fs::write(part.join("checkpoints/latest"), "0000000002").unwrap();
    // The stopped process's TensorBoard events went on past the checkpoint (to step 600).
    let first_events = std::fs::read_dir(full.join("tb"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|f| !read_events(f).iter().any(|e| e.0 == RESTART))
        .unwrap();
    std::fs::create_dir_all(part.join("tb")).unwrap();
    std::fs::copy(&first_events, part.join("tb/0-stopped")).unwrap();
    let out = resume(&part, &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    // The resumed file starts with a restart marker one step after the checkpoint's 400;
    // read as TensorBoard does (a marker drops the earlier files' events at its step and
    // after), every episode is there once.
    let mut seen: Vec<(String, u64, f32)> = read_events(&part.join("tb/0-stopped"));
    let resumed = std::fs::read_dir(part.join("tb"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|f| !f.ends_with("0-stopped"))
        .unwrap();
    let events = read_events(&resumed);
    assert_eq!((events[0].0.as_str(), events[0].1), (RESTART, 401));
    seen.retain(|e| e.1 < 401);
    seen.extend(events);
    let steps: Vec<u64> = seen
        .iter()
        .filter(|e| e.0 == "episode/return")
        .map(|e| e.1)
        .collect();
    assert_eq!(steps, [200, 400, 600]);
    // Its progress rates count from where this process started.
    let progress: serde_json::Value =
        serde_json::from_str(&String::from_utf8(read(&part, "progress.json")).unwrap()).unwrap();
    assert_eq!(
        (&progress["started_episodes"], &progress["episodes"]),
        (&serde_json::json!(2), &serde_json::json!(3)),
        "{progress}"
    );
    tests::assert_same_files(
        &part,
        &full,
        &[
            "episodes.csv",
            "updates.csv",
            "eval.csv",
            "checkpoint.safetensors",
        ],
        "resumed from episode 2 against the run that never stopped",
    );
    // The epsilon schedule went on across the stop (0.4, 0.3, then 0.2 after it).
    let eps = tests::csv_column(&part.join("episodes.csv"), "epsilon");
    assert_eq!(eps, ["0.400000", "0.300000", "0.200000"]);
    // Extending a finished run: a larger total goes on from its last checkpoint, and the
    // config it went on with is recorded (the earlier one kept).
    let out = resume(&part, &["--set", "train.total_env_steps=800"]);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["episodes"], 4, "{report}");
    assert!(String::from_utf8(read(&part, "config.toml"))
        .unwrap()
        .contains("800"));
    assert!(part.join("config.1.toml").exists());

    // Bad input: exit 2 naming what is wrong, nothing changed.
    let (episodes, config) = (read(&part, "episodes.csv"), read(&part, "config.toml"));
    for (args, needle) in [
        (
            vec!["--set", "network.actor_hidden=[32]"],
            "another method or network layout",
        ),
        (vec!["--set", "train.threads=0"], "train.threads"),
    ] {
        let out = resume(&part, &args);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert_eq!(
            read(&part, "episodes.csv"),
            episodes,
            "{args:?}: nothing changed"
        );
        assert_eq!(
            read(&part, "config.toml"),
            config,
            "{args:?}: nothing changed"
        );
        assert!(!part.join("config.2.toml").exists(), "{args:?}");
    }
    let out = resume(&runs.join("none"), &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        texts(&out).1.contains("none/config.toml"),
        "{}",
        texts(&out).1
    );
    std::fs::remove_dir_all(part.join("checkpoints")).unwrap();
    let out = resume(&part, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        texts(&out).1.contains("checkpoints/latest"),
        "{}",
        texts(&out).1
    );
    std::fs::remove_dir_all(&runs).ok();
}

#[test]
fn ctrl_c_saves_a_train_local_run_and_it_resumes_exactly() {
    let runs = runs_dir("sigint");
    let dir = runs.join("stopped");
    let runs_set = format!("train.runs_dir=\"{}\"", runs.display());
    let mut c = bin("learner");
    c.args([
        "train-local",
        "--config",
        "configs/pendulum/sac.toml",
        "--run-id",
        "stopped",
    ])
    .args(["--set", "train.total_env_steps=1000000", "--set", &runs_set])
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped());
    let child = c.spawn().unwrap();
    let start = std::time::Instant::now();
    while !dir.join("progress.json").exists() {
        assert!(start.elapsed() < LIMIT, "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let out = tests::wait_with_watchdog(child, LIMIT);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("train-local --resume"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let stopped = report["episodes"].as_u64().unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap(),
        format!("{stopped:010}"),
        "saved as it stood"
    );
    // The progress bar tells a stopped run from a finished one, and does not wait for it.
    let out = progress(&dir);
    let (_, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("stopped before the end"), "{stderr}");
    // SAC has no schedule, so the total does not change its course: resumed to a total a
    // few episodes on, the run equals one that went there in one go.
    let total = format!("train.total_env_steps={}", (stopped + 3) * 200);
    let out = resume(&dir, &["--set", &total]);
    assert!(out.status.success(), "{}", texts(&out).1);
    // The report says where each of the two processes ran, and how far each went.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let segments = report["segments"]
        .as_array()
        .expect("segments in report.json");
    assert_eq!(segments.len(), 2, "{report}");
    assert_eq!(segments[0]["to_env_steps"], segments[1]["from_env_steps"]);
    assert_eq!(segments[1]["to_env_steps"], report["env_steps"]);
    let kernels = &segments[1]["kernels"];
    assert!(
        kernels["cpu_vendor"]
            .as_str()
            .is_some_and(|v| !v.is_empty()),
        "{kernels}"
    );
    assert_eq!(kernels["dispatch_by_features"], true, "{kernels}");
    let mut c = bin("learner");
    c.args([
        "train-local",
        "--config",
        "configs/pendulum/sac.toml",
        "--run-id",
        "whole",
    ])
    .args(["--set", &total, "--set", &runs_set]);
    let out = run(c, LIMIT);
    assert!(out.status.success(), "{}", texts(&out).1);
    tests::assert_same_files(
        &dir,
        &runs.join("whole"),
        &[
            "episodes.csv",
            "updates.csv",
            "eval.csv",
            "checkpoint.safetensors",
        ],
        "stopped with Ctrl-C and resumed against one run",
    );
    std::fs::remove_dir_all(&runs).ok();
}

#[test]
fn the_learnable_profile_resumes_exactly() {
    // Pick-and-Lift with every stateful aid of the learnable profile: demonstrations
    // (their sampling stream), observation normalization (its statistics), HER copies
    // and 3-step windows, expert starts; a checkpoint every 2 episodes, all kept.
    let runs = runs_dir("learnable");
    let sets = [
        "--set",
        "replay.demo_episodes=3",
        "--set",
        "replay.demo_share=0.25",
        "--set",
        "algo.normalize_observations=true",
        "--set",
        "replay.her_copies=1",
        "--set",
        "algo.n_step=3",
        "--set",
        "curriculum.expert_start_share=0.5",
        "--set",
        "network.actor_hidden=[16, 16]",
        "--set",
        "network.critic_hidden=[16, 16]",
        "--set",
        "train.checkpoint_every=2",
        "--set",
        "train.keep_checkpoints=100",
        "--set",
        "train.total_env_steps=300",
        "--set",
        "algo.min_replay=1",
    ];
    let out = train_with(
        &runs,
        "full",
        "configs/learnable/pick-and-lift/sac.toml",
        &sets,
    );
    assert!(out.status.success(), "{}", texts(&out).1);
    let full = runs.join("full");
    let part = runs.join("part");
    std::fs::create_dir_all(part.join("checkpoints")).unwrap();
    for f in ["config.toml", "episodes.csv", "updates.csv", "eval.csv"] {
        std::fs::copy(full.join(f), part.join(f)).unwrap();
    }
    let from = full.join("checkpoints/0000000002");
    let to = part.join("checkpoints/0000000002");
    std::fs::create_dir_all(&to).unwrap();
    for f in [
        "learner.safetensors",
        "replay.bin",
        "resume.json",
        "SHA256SUMS",
    ] {
        std::fs::copy(from.join(f), to.join(f)).unwrap();
    }
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(to.join("resume.json")).unwrap()).unwrap();
    assert!(
        state["demo_rng"].is_array(),
        "the demonstrations' stream is saved"
    );
    std::fs::write(part.join("checkpoints/latest"), "0000000002").unwrap();
    // The same checkpoint compacted (another one beside it, which goes).
    let compacted = runs.join("compacted");
    tests::copy_dir(&part, &compacted);
    tests::copy_dir(
        &full.join("checkpoints/0000000004"),
        &compacted.join("checkpoints/0000000004"),
    );
    let out = run(
        {
            let mut c = bin("learner");
            c.args(["compact", "--json"]).arg(&compacted);
            c
        },
        LIMIT,
    );
    assert!(out.status.success(), "{}", texts(&out).1);
    let report: serde_json::Value = serde_json::from_str(&texts(&out).0).unwrap();
    let replayed = report["replayed_episodes"].as_u64().unwrap();
    assert!(replayed >= 2, "{report}");
    assert!(
        report["bytes_after"].as_u64().unwrap() * 10 < report["bytes_before"].as_u64().unwrap(),
        "{report}"
    );
    let kept = compacted.join("checkpoints/0000000002");
    assert!(!kept.join("replay.bin").exists() && kept.join("replay.log.gz").exists());
    assert!(!compacted.join("checkpoints/0000000004").exists());
    // The distributed runtime's reader names it and what goes on with it.
    let mut c = bin("learner");
    c.arg("resume-check").arg(&compacted);
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("compacted"), "{}", texts(&out).1);
    // Physics that play the episodes out differently (here a changed finger force) are
    // refused before anything is written.
    let changed = runs.join("changed");
    tests::copy_dir(&compacted, &changed);
    let out = resume(&changed, &["--set", "env.finger_force=4.0"]);
    let stderr = texts(&out).1;
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("replay.log.gz") && stderr.contains("plays out differently"),
        "{stderr}"
    );
    assert!(!changed.join("checkpoints/0000000002/replay.bin").exists());
    for dir in [&part, &compacted] {
        let out = resume(dir, &[]);
        assert!(out.status.success(), "{}", texts(&out).1);
        tests::assert_same_files(
            dir,
            &full,
            &[
                "episodes.csv",
                "updates.csv",
                "eval.csv",
                "checkpoint.safetensors",
            ],
            "the learnable profile resumed from episode 2 (a full and a compacted checkpoint) against the run that never stopped",
        );
    }
    let episodes = std::fs::read_to_string(full.join("episodes.csv")).unwrap();
    assert!(episodes.lines().count() > 3, "{episodes}");
}

/// The `weight_version` column of a run's episodes.csv.
fn weight_versions(run: &std::path::Path) -> Vec<u64> {
    tests::csv_column(&run.join("episodes.csv"), "weight_version")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect()
}

#[test]
fn overlapped_acting_lags_one_update_repeats_and_resumes_exactly() {
    // Pendulum SAC, 5 episodes of 200 steps, updates from the second episode end on; a
    // checkpoint every 2 episodes, all kept.
    let runs = runs_dir("overlap");
    let mut sets = vec![
        "--set",
        "train.total_env_steps=1000",
        "--set",
        "train.checkpoint_every=2",
        "--set",
        "train.keep_checkpoints=100",
        "--set",
        "algo.min_replay=300",
    ];
    let out = train(&runs, "sequential", &sets);
    assert!(out.status.success(), "{}", texts(&out).1);
    sets.extend(["--set", "train.overlap_acting=true"]);
    for id in ["full", "again"] {
        let out = train(&runs, id, &sets);
        assert!(out.status.success(), "{id}: {}", texts(&out).1);
    }
    let full = runs.join("full");
    // Acting, then training: episode k acts with the weights of k updates once there are
    // any; overlapped, with those of the update before.
    assert_eq!(weight_versions(&runs.join("sequential")), [0, 0, 1, 2, 3]);
    assert_eq!(weight_versions(&full), [0, 0, 0, 1, 2]);
    let files = [
        "episodes.csv",
        "updates.csv",
        "eval.csv",
        "checkpoint.safetensors",
    ];
    tests::assert_same_files(&runs.join("again"), &full, &files, "the same seed again");
    // The checkpoint after episode 2 keeps episode 3, acted but not trained on (its
    // transitions in replay); resumed from there, the run goes on as the one that never
    // stopped.
    let from = full.join("checkpoints/0000000002");
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(from.join("resume.json")).unwrap()).unwrap();
    assert_eq!(state["runtime"]["episode"]["length"], 200, "{state}");
    assert!(state["runtime"]["episode"]["closest"].is_null(), "{state}");
    let part = runs.join("part");
    let to = part.join("checkpoints/0000000002");
    std::fs::create_dir_all(&to).unwrap();
    for f in ["config.toml", "episodes.csv", "updates.csv", "eval.csv"] {
        std::fs::copy(full.join(f), part.join(f)).unwrap();
    }
    for f in [
        "learner.safetensors",
        "replay.bin",
        "resume.json",
        "SHA256SUMS",
    ] {
        std::fs::copy(from.join(f), to.join(f)).unwrap();
    }
    std::fs::write(part.join("checkpoints/latest"), "0000000002").unwrap();
    // The distributed runtime would act the pending episode again: refused, named.
    let mut check = bin("learner");
    check.args(["resume-check", part.to_str().unwrap()]);
    let out = tests::run(check, Duration::from_secs(60));
    let stderr = texts(&out).1;
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("learner train-local --resume"), "{stderr}");
    let out = resume(&part, &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    tests::assert_same_files(&part, &full, &files, "overlapped, resumed from episode 2");
    std::fs::remove_dir_all(&runs).ok();
}

#[test]
fn a_sweep_runs_configs_by_seeds_skips_finished_runs_and_refuses_bad_input() {
    let out_dir = runs_dir("sweep");
    let sweep = |extra: &[&str]| {
        let mut c = bin("lab");
        c.args([
            "sweep",
            "--config",
            "configs/pendulum/sac.toml",
            "--config",
            "configs/pendulum/ebe_ac.toml",
            "--seeds",
            "1,2",
            "--jobs",
            "2",
            "--eval-episodes",
            "2",
            "--set",
            "train.total_env_steps=600",
            "--set",
            "train.eval_every=1",
            "--set",
            "algo.gradient_steps=5",
            "--out",
        ])
        .arg(&out_dir)
        .args(extra);
        run(c, LIMIT)
    };
    let out = sweep(&[]);
    let (table, log) = texts(&out);
    assert!(out.status.success(), "{log}");
    assert_eq!(log.matches("[sweep] start").count(), 4, "{log}");
    for row in [
        "| pendulum-sac | sac | 2 |",
        "| pendulum-ebe_ac | ebe_ac(0.1) | 2 |",
    ] {
        assert!(table.contains(row), "{table}");
    }
    let csv = std::fs::read_to_string(out_dir.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "a row per run: {csv}");
    for f in ["curves.png", "terms.png", "pendulum-sac-s2/final_eval.json"] {
        assert!(out_dir.join(f).exists(), "{f}");
    }
    // Again: every run is finished, nothing starts.
    let out = sweep(&[]);
    let (_, log) = texts(&out);
    assert!(
        out.status.success() && !log.contains("[sweep] start"),
        "{log}"
    );
    // A run stopped early (its report short of the total, as Ctrl-C leaves it) resumes.
    let report = out_dir.join("pendulum-sac-s1/report.json");
    let mut r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    r["env_steps"] = serde_json::json!(200);
    std::fs::write(&report, r.to_string()).unwrap();
    // --report-only starts nothing and tables the finished runs, naming the other.
    let out = sweep(&["--report-only"]);
    let (table, log) = texts(&out);
    assert!(
        out.status.success() && !log.contains("[sweep] start"),
        "{log}"
    );
    assert!(table.contains("| pendulum-sac | sac | 1 |"), "{table}");
    assert!(
        table.contains("Not finished yet, so not in these tables: pendulum-sac-s1."),
        "{table}"
    );
    let csv = std::fs::read_to_string(out_dir.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "the finished runs: {csv}");
    let out = sweep(&[]);
    let (_, log) = texts(&out);
    assert!(out.status.success(), "{log}");
    assert_eq!(log.matches("[sweep] start").count(), 1, "{log}");
    assert!(log.contains("pendulum-sac-s1 (resume)"), "{log}");
    // Another config for the same runs, or a bad flag: exit 2, nothing started.
    for bad in [
        &["--set", "algo.lr=0.1"][..],
        &["--jobs", "0"][..],
        &["--seeds", "1,1"][..],
        &["--eval-episodes", "0"][..],
    ] {
        let out = sweep(bad);
        let (_, log) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "{bad:?}: {log}");
        assert!(!log.contains("[sweep] start"), "{log}");
    }
}

/// Flips a byte of `path` at `at` (from the end if negative).
fn flip(path: &std::path::Path, at: i64) {
    let mut bytes = std::fs::read(path).unwrap();
    let i = if at < 0 { bytes.len() as i64 + at } else { at } as usize;
    bytes[i] ^= 0x40;
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn a_changed_checkpoint_file_is_refused_by_name() {
    // Issue: flipped bytes in replay.bin or the weights, or an edited resume.json, were
    // resumed and evaluated as if nothing had happened.
    let runs = runs_dir("sums");
    let out = train(&runs, "r", &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let dir = runs.join("r");
    let latest = dir
        .join("checkpoints")
        .join(std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap());
    let before = std::fs::read(dir.join("episodes.csv")).unwrap();
    let check = |file: &str| {
        let mut c = bin("learner");
        c.arg("resume-check").arg(&dir);
        let out = run(c, LIMIT);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "resume-check, {file}: {stderr}");
        assert!(
            stderr.contains(file) && stderr.contains("checksum"),
            "{stderr}"
        );
        let out = resume(&dir, &["--set", "train.total_env_steps=800"]);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "resume, {file}: {stderr}");
        assert!(stderr.contains(file), "{stderr}");
        assert_eq!(
            std::fs::read(dir.join("episodes.csv")).unwrap(),
            before,
            "nothing written"
        );
    };
    for (file, at) in [
        ("replay.bin", -100),
        ("learner.safetensors", -400),
        ("resume.json", 20),
    ] {
        let path = latest.join(file);
        flip(&path, at);
        check(file);
        flip(&path, at); // back as it was
    }
    let out = resume(&dir, &["--set", "train.total_env_steps=800"]);
    assert!(out.status.success(), "restored: {}", texts(&out).1);

    let weights = dir.join("checkpoint.safetensors");
    flip(&weights, -400);
    let mut c = bin("learner");
    c.args(["eval", "--episodes", "1", "--checkpoint"])
        .arg(&weights);
    let out = run(c, LIMIT);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "eval: {stderr}");
    assert!(
        stderr.contains("checkpoint.safetensors") && stderr.contains("checksum"),
        "{stderr}"
    );
    // Evaluating nothing, or a checkpoint that is not there: exit 2, naming what is wrong.
    for (args, needle) in [
        (vec!["--episodes", "0"], "--episodes"),
        (vec![], "--checkpoint"),
    ] {
        let mut c = bin("learner");
        c.arg("eval").args(&args).arg("--checkpoint");
        if args.is_empty() {
            c.arg(runs.join("no-such/checkpoint.safetensors"));
        } else {
            c.arg(&weights);
        }
        let out = run(c, LIMIT);
        let (stdout, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "eval {args:?}: {stderr}");
        assert!(
            stderr.contains(needle) && !stderr.contains("config.toml"),
            "{stderr}"
        );
        assert!(stdout.is_empty(), "no made-up figures: {stdout}");
    }
    // The actor's renderer reads the same file: refused too.
    let mut c = bin("actor");
    c.args(["render", "--checkpoint"])
        .arg(&weights)
        .arg("--out")
        .arg(runs.join("render"));
    let out = run(c, LIMIT);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "render: {stderr}");
    assert!(stderr.contains("checksum"), "{stderr}");
    assert!(!runs.join("render").exists(), "nothing drawn");
    flip(&weights, -400);

    // Issue: deleting the checksum list turned the check off. A missing list is refused
    // as a wrong one is, naming it, unless --unverified says to go on.
    let newest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    let sums = dir.join("checkpoints").join(newest).join("SHA256SUMS");
    std::fs::remove_file(&sums).unwrap();
    let out = resume(&dir, &["--set", "train.total_env_steps=1000"]);
    let (_, stderr) = texts(&out);
    assert_eq!(
        out.status.code(),
        Some(2),
        "resume without SHA256SUMS: {stderr}"
    );
    assert!(
        stderr.contains("SHA256SUMS") && stderr.contains("--unverified"),
        "{stderr}"
    );
    std::fs::remove_file(dir.join("checkpoint.safetensors.sha256")).unwrap();
    for unverified in [false, true] {
        let mut c = bin("learner");
        c.args(["eval", "--episodes", "1", "--checkpoint"])
            .arg(&weights);
        if unverified {
            c.arg("--unverified");
        }
        let out = run(c, LIMIT);
        let (_, stderr) = texts(&out);
        if unverified {
            assert!(out.status.success(), "eval --unverified: {stderr}");
        } else {
            assert_eq!(out.status.code(), Some(2), "eval without .sha256: {stderr}");
            assert!(stderr.contains(".sha256"), "{stderr}");
        }
    }
    std::fs::remove_dir_all(&runs).ok();
}

/// `lab progress DIR` (no --pid), with a watchdog.
fn progress(dir: &std::path::Path) -> std::process::Output {
    let mut c = bin("lab");
    c.arg("progress").arg(dir);
    run(c, Duration::from_secs(30))
}

#[test]
fn progress_ends_for_a_finished_a_dead_and_a_missing_run() {
    // Issue: `lab progress` on a missing or dead run waited forever.
    let runs = runs_dir("progress");
    let out = train(&runs, "r", &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let dir = runs.join("r");
    let t = std::time::Instant::now();
    let out = progress(&dir);
    assert!(out.status.success(), "{}", texts(&out).1);
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "a finished run: at once"
    );
    // A run that died without a word: its progress.json says neither done nor ended.
    let path = dir.join("progress.json");
    let mut p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    p["done"] = false.into();
    p["ended"] = false.into();
    std::fs::write(&path, p.to_string()).unwrap();
    let out = progress(&dir);
    let (_, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("not running"), "a dead run: {stderr}");
    let out = progress(&runs.join("missing"));
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("missing"), "{stderr}");
    std::fs::remove_dir_all(&runs).ok();
}

#[test]
fn eval_csv_has_one_row_per_evaluation_and_eval_defaults_to_the_runs_episodes() {
    // Issue: the final evaluation wrote a second row when the episode count was a multiple
    // of train.eval_every; `learner eval` ran 20 episodes where training ran 10.
    let runs = runs_dir("evalrows");
    let out = train(&runs, "r", &["--set", "train.eval_every=3"]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let dir = runs.join("r");
    let csv = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    let episodes: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(episodes, ["3"], "one row for episode 3: {csv}");
    let mut c = bin("learner");
    c.args(["eval", "--json", "--checkpoint"])
        .arg(dir.join("checkpoint.safetensors"));
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let r: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(r["episodes"], 2, "train.eval_episodes of the run: {r}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        r["success_rate"], report["final_eval"]["success_rate"],
        "the same episodes as the final evaluation"
    );
    std::fs::remove_dir_all(&runs).ok();
}

/// The full PyTorch venv of `deploy/bench-update.sh`, if it is installed here.
fn full_torch_python() -> Option<std::path::PathBuf> {
    let cache = std::env::var_os("EBE_CACHE")
        .map(std::path::PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| std::path::Path::new(&h).join(".cache/ebe-ac"))
        })?;
    let venv = cache.join("torch-full-2.13.0");
    venv.join(".complete")
        .exists()
        .then(|| venv.join("bin/python"))
}

#[test]
fn an_exported_policy_is_rebuilt_in_pytorch_from_the_file_alone() {
    // EBE-AC with observation normalization: two policies, each with its normalizer.
    let runs = runs_dir("export");
    let out = train_with(
        &runs,
        "e1",
        "configs/pendulum/ebe_ac.toml",
        &["--set", "algo.normalize_observations=true"],
    );
    assert!(out.status.success(), "{}", texts(&out).1);
    let checkpoint = runs.join("e1/checkpoint.safetensors");
    let file = runs.join("policies.safetensors");
    let mut c = bin("learner");
    c.args(["export", "--json", "--checkpoint"])
        .arg(&checkpoint)
        .arg("--out")
        .arg(&file);
    let out = run(c, LIMIT);
    assert!(out.status.success(), "{}", texts(&out).1);
    // The header: Sequential names per policy, and what a loader needs to know.
    let bytes = std::fs::read(&file).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let meta = &header["__metadata__"];
    assert_eq!(meta["policies"], "pi_s,pi_z", "{meta}");
    assert_eq!(meta["method"], "ebe_ac");
    assert_eq!(meta["pi_z.input"], "observation,z");
    assert_eq!(meta["pi_s.normalized"], "true");
    for name in [
        "pi_s.obs_mean",
        "pi_s.obs_inv_std",
        "pi_s.0.weight",
        "pi_s.0.bias",
        "pi_z.4.weight",
        "pi_z.check.inputs",
        "pi_z.check.mean_actions",
    ] {
        assert!(header.get(name).is_some(), "{name} in {header}");
    }
    // PyTorch, from the file alone, acts as the pure-Rust policy did.
    match full_torch_python() {
        Some(python) => {
            let mut c = std::process::Command::new(python);
            c.arg(tests::workspace_root().join("examples/load_policy.py"))
                .arg(&file);
            let out = run(c, LIMIT);
            let (stdout, stderr) = texts(&out);
            assert!(out.status.success(), "{stderr}");
            let r: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
            assert!(r["max_abs_diff"].as_f64().unwrap() <= 1e-5, "{r}");
        }
        None => eprintln!(
            "no full torch venv (deploy/bench-update.sh installs it): load_policy.py not run"
        ),
    }
    // Bad input: exit 2, nothing written.
    for (checkpoint, out) in [
        (runs.join("missing.safetensors"), runs.join("a.safetensors")),
        (checkpoint.clone(), runs.join("no-such-dir/b.safetensors")),
    ] {
        let mut c = bin("learner");
        c.args(["export", "--checkpoint"])
            .arg(&checkpoint)
            .arg("--out")
            .arg(&out);
        let result = run(c, LIMIT);
        assert_eq!(result.status.code(), Some(2), "{}", texts(&result).1);
        assert!(!out.exists());
    }
    use std::os::unix::fs::FileTypeExt;
    // An --out that would destroy something is refused, and nothing changes: the
    // checkpoint itself, another file of the run, a FIFO (as a device would be).
    let fifo = runs.join("fifo");
    let path = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(path.as_ptr(), 0o600) }, 0);
    let before = std::fs::read(&checkpoint).unwrap();
    let config = std::fs::read(runs.join("e1/config.toml")).unwrap();
    for (out, why) in [
        (checkpoint.clone(), "is the checkpoint"),
        (runs.join("e1/config.toml"), "a file of the run"),
        (fifo.clone(), "not a regular file"),
    ] {
        let mut c = bin("learner");
        c.args(["export", "--checkpoint"])
            .arg(&checkpoint)
            .arg("--out")
            .arg(&out);
        let result = run(c, LIMIT);
        let stderr = texts(&result).1;
        assert_eq!(result.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains("--out") && stderr.contains(why), "{stderr}");
    }
    assert_eq!(
        std::fs::read(&checkpoint).unwrap(),
        before,
        "checkpoint untouched"
    );
    assert_eq!(std::fs::read(runs.join("e1/config.toml")).unwrap(), config);
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    // A file of the export's stem with the old temp extension is someone else's: kept. An
    // earlier export in the run directory may be replaced.
    let bystander = runs.join("e1/policy.tmp");
    std::fs::write(&bystander, "k").unwrap();
    for _ in 0..2 {
        let mut c = bin("learner");
        c.args(["export", "--checkpoint"])
            .arg(&checkpoint)
            .arg("--out")
            .arg(runs.join("e1/policy.safetensors"));
        let result = run(c, LIMIT);
        assert!(result.status.success(), "{}", texts(&result).1);
    }
    assert_eq!(std::fs::read_to_string(&bystander).unwrap(), "k");
    std::fs::remove_dir_all(&runs).ok();
}

/// The scalars of TensorFlow event files, read from the bytes: every record's two masked
/// CRC-32C checked, each `Event`'s step and its summary values decoded.
/// The tag under which [`read_events`] reports a restart marker (`SessionLog` START).
const RESTART: &str = "SessionLog.START";

/// The scalars of an event file as (tag, step, value), a restart marker as ([`RESTART`],
/// step, 0), each record's length and data checked against its CRCs.
fn read_events(file: &std::path::Path) -> Vec<(String, u64, f32)> {
    fn crc32c(data: &[u8]) -> u32 {
        // Bit by bit (no table): an independent check of the writer's.
        let mut c = !0u32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    (c >> 1) ^ 0x82f6_3b78
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let masked = |d: &[u8]| ((crc32c(d) >> 15) | (crc32c(d) << 17)).wrapping_add(0xa282_ead8);
    fn varint(b: &[u8], i: &mut usize) -> u64 {
        let (mut v, mut shift) = (0u64, 0);
        loop {
            let byte = b[*i];
            *i += 1;
            v |= ((byte & 0x7f) as u64) << shift;
            if byte < 0x80 {
                return v;
            }
            shift += 7;
        }
    }
    /// (field, wire type, payload bytes or the varint) of each field of a message.
    fn fields(b: &[u8]) -> Vec<(u64, u64, Vec<u8>, u64)> {
        let (mut i, mut out) = (0, Vec::new());
        while i < b.len() {
            let key = varint(b, &mut i);
            let (field, wire) = (key >> 3, key & 7);
            match wire {
                0 => {
                    let v = varint(b, &mut i);
                    out.push((field, wire, Vec::new(), v));
                }
                1 => {
                    out.push((field, wire, b[i..i + 8].to_vec(), 0));
                    i += 8;
                }
                2 => {
                    let n = varint(b, &mut i) as usize;
                    out.push((field, wire, b[i..i + n].to_vec(), 0));
                    i += n;
                }
                5 => {
                    out.push((field, wire, b[i..i + 4].to_vec(), 0));
                    i += 4;
                }
                w => panic!("wire type {w}"),
            }
        }
        out
    }
    let bytes = std::fs::read(file).unwrap();
    let (mut i, mut out) = (0, Vec::new());
    while i < bytes.len() {
        let len = &bytes[i..i + 8];
        assert_eq!(
            u32::from_le_bytes(bytes[i + 8..i + 12].try_into().unwrap()),
            masked(len)
        );
        let n = u64::from_le_bytes(len.try_into().unwrap()) as usize;
        let data = &bytes[i + 12..i + 12 + n];
        let crc = u32::from_le_bytes(bytes[i + 12 + n..i + 16 + n].try_into().unwrap());
        assert_eq!(crc, masked(data), "record at byte {i}");
        i += 16 + n;
        let event = fields(data);
        let step = event.iter().find(|f| f.0 == 2).map_or(0, |f| f.3);
        for log in event.iter().filter(|f| f.0 == 7) {
            if fields(&log.2).iter().any(|f| f.0 == 1 && f.3 == 1) {
                out.push((RESTART.to_string(), step, 0.0));
            }
        }
        for summary in event.iter().filter(|f| f.0 == 5) {
            for value in fields(&summary.2).iter().filter(|f| f.0 == 1) {
                let v = fields(&value.2);
                let tag =
                    String::from_utf8(v.iter().find(|f| f.0 == 1).unwrap().2.clone()).unwrap();
                let x = f32::from_le_bytes(
                    v.iter().find(|f| f.0 == 2).unwrap().2[..4]
                        .try_into()
                        .unwrap(),
                );
                out.push((tag, step, x));
            }
        }
    }
    out
}

#[test]
fn training_writes_tensorboard_scalars_that_read_back() {
    let runs = runs_dir("tb");
    let out = train_with(&runs, "t1", "configs/pendulum/ebe_ac.toml", &[]);
    assert!(out.status.success(), "{}", texts(&out).1);
    let dir = runs.join("t1/tb");
    let files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    assert!(files[0]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with("events.out.tfevents."));
    let scalars = read_events(&files[0]);
    let episodes: Vec<_> = scalars.iter().filter(|s| s.0 == "episode/return").collect();
    assert_eq!(episodes.len(), 3, "one per episode of the 600 env steps");
    assert_eq!(episodes.last().unwrap().1, 600, "at the env step");
    for tag in [
        "train/critic_loss",
        "train/mi",
        "train/temperature_z",
        "eval/success_rate",
        "episode/success",
    ] {
        assert!(scalars.iter().any(|s| s.0 == tag), "{tag}");
    }
    assert!(scalars.iter().all(|s| s.2.is_finite()));
    // The episode returns are the ones in episodes.csv.
    let returns = tests::csv_column(&runs.join("t1/episodes.csv"), "return");
    assert_eq!(returns.len(), episodes.len());
    for (value, e) in returns.iter().zip(&episodes) {
        let want: f32 = value.parse().unwrap();
        assert!(
            (want - e.2).abs() <= 1e-3 * want.abs().max(1.0),
            "{want} vs {}",
            e.2
        );
    }
    std::fs::remove_dir_all(&runs).ok();
}
