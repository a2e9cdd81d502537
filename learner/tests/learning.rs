//! Learning, checked against outside numbers, and the run's files: SAC on Pendulum
//! against the published SAC results, EBE-AC on Pendulum, checkpoints and determinism.

use common::Config;
use learner::evaluation::load_learner;
use learner::run_dir::create_run_dir;
use learner::train_local::train_local;
use learner::trainer::TrainReport;
use std::path::PathBuf;

fn config(file: &str, sets: &[&str]) -> (Config, PathBuf) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let runs = std::env::temp_dir().join(format!(
        "learning-{}-{}",
        std::process::id(),
        sets.join("_").len()
    ));
    let mut all: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    all.push(format!("train.runs_dir=\"{}\"", runs.display()));
    let cfg = Config::load(Some(&root.join(file)), &all).unwrap();
    (cfg, runs)
}

fn train(cfg: &Config, id: &str) -> (TrainReport, PathBuf) {
    let dir = create_run_dir(cfg, Some(id)).unwrap();
    (train_local(cfg, &dir, false).unwrap(), dir)
}

fn eval_returns(dir: &std::path::Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("eval.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn sac_solves_pendulum_like_the_published_results() {
    // Budget: 6,000 env steps (30 episodes) with one gradient step per env step, as
    // rl-baselines3-zoo (-202 +- 61 after 20k steps) and RLlib (-150 after ~7k) do.
    let (cfg, runs) = config("configs/pendulum/sac.toml", &["train.total_env_steps=6000"]);
    let (report, dir) = train(&cfg, "sac");
    eprintln!("SAC Pendulum: {report:?}");
    assert!(
        report.final_eval.mean_return >= -250.0,
        "deterministic eval over 10 episodes: {}",
        report.final_eval.mean_return
    );
    assert_eq!(report.env_steps, 6000);
    // The files of the run.
    let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let header = episodes.lines().next().unwrap();
    for col in [
        "return",
        "angle",
        "velocity",
        "torque",
        "success",
        "weight_version",
        "epsilon",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    assert_eq!(episodes.lines().count(), 31);
    let updates = std::fs::read_to_string(dir.join("updates.csv")).unwrap();
    assert!(updates
        .lines()
        .next()
        .unwrap()
        .contains("critic_loss,actor_loss,temperature,mean_q"));
    std::fs::remove_dir_all(runs).ok();
}

#[test]
fn ebe_ac_trains_on_pendulum_without_nan_and_pi_s_improves() {
    let (cfg, runs) = config(
        "configs/pendulum/ebe_ac.toml",
        &["train.total_env_steps=6000", "train.eval_every=5"],
    );
    // train_local stops with an error on any non-finite loss or weight.
    let (report, dir) = train(&cfg, "ebe");
    let evals = eval_returns(&dir);
    eprintln!("EBE-AC Pendulum evals of pi_s: {evals:?}");
    let (first, last) = (evals[0], *evals.last().unwrap());
    assert!(
        last > first + 300.0 && last > -400.0,
        "pi_s: {first} -> {last}"
    );
    let updates = std::fs::read_to_string(dir.join("updates.csv")).unwrap();
    let header: Vec<&str> = updates.lines().next().unwrap().split(',').collect();
    let mi = header.iter().position(|c| *c == "mi").unwrap();
    for line in updates.lines().skip(1) {
        let v: f64 = line.split(',').nth(mi).unwrap().parse().unwrap();
        assert!(
            v.is_finite() && v <= -(0.1f64.ln()) + 1e-6,
            "mean i within its bound: {v}"
        );
    }
    assert!(report.learner_steps > 0);
    std::fs::remove_dir_all(runs).ok();
}

#[test]
fn checkpoints_restore_the_learner_and_runs_are_deterministic() {
    let sets = ["train.total_env_steps=1200", "train.eval_episodes=2"];
    let (cfg, runs) = config("configs/pendulum/ebe_ac.toml", &sets);
    let (a, dir_a) = train(&cfg, "a");
    let (_, dir_b) = train(&cfg, "b");
    let read = |d: &PathBuf, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(
        read(&dir_a, "episodes.csv"),
        read(&dir_b, "episodes.csv"),
        "same seed, same run"
    );
    assert_eq!(read(&dir_a, "updates.csv"), read(&dir_b, "updates.csv"));

    let (learner, counters) = load_learner(&cfg, &dir_a.join("checkpoint.safetensors")).unwrap();
    assert_eq!(
        (counters.env_steps, counters.learner_steps),
        (a.env_steps, a.learner_steps)
    );
    let (fresh, _) = load_learner(&cfg, &dir_b.join("checkpoint.safetensors")).unwrap();
    let (x, y) = (learner.state(), fresh.state());
    assert_eq!(x.len(), y.len());
    for ((n1, t1), (n2, t2)) in x.iter().zip(&y) {
        assert_eq!(n1, n2);
        assert!(t1.equal(t2), "{n1} restored exactly");
    }
    assert!(
        x.iter().any(|(n, _)| n == "pi_z.critic_adam_v"),
        "optimizer state is saved"
    );

    // A checkpoint of another method does not load.
    let mut other = cfg.clone();
    other.algo.method = common::config::Method::Sac;
    let err = load_learner(&other, &dir_a.join("checkpoint.safetensors"))
        .err()
        .unwrap();
    assert!(
        format!("{err:#}").contains("another method or network layout"),
        "{err:#}"
    );
    let a_seed = {
        let mut c = cfg.clone();
        c.run.seed = 2;
        let (r, d) = train(&c, "c");
        assert_ne!(
            read(&d, "episodes.csv"),
            read(&dir_a, "episodes.csv"),
            "another seed differs"
        );
        r
    };
    assert_eq!(a_seed.env_steps, 1200);
    std::fs::remove_dir_all(runs).ok();
}
