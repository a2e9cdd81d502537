//! Runs through the real processes (replay, learner, actors over iceoryx2) on 2 cores with
//! one actor: counters that match, the ratio of gradient steps per episode, advancing
//! weights, clean exits and no leftovers, no loss with a slow replay, and the lockstep run
//! that reproduces train-local exactly.

use std::time::Duration;
use tests::{bin, run, texts, Cluster};

const WATCHDOG: Duration = Duration::from_secs(240);

fn all_ok(c: &mut Cluster) {
    let codes = c.wait(WATCHDOG);
    for (name, code) in &codes {
        assert_eq!(*code, Some(0), "{name} exited {code:?}\n{}", c.logs());
    }
    assert!(
        c.leftover_shm().is_empty(),
        "shared memory left: {:?}",
        c.leftover_shm()
    );
}

fn u(v: &serde_json::Value, k: &str) -> u64 {
    v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"))
}

/// Episodes of the run's episodes.csv: (weight_version, learner_steps) per row.
fn episode_rows(c: &Cluster) -> Vec<Vec<String>> {
    std::fs::read_to_string(c.run_dir.join("episodes.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn pendulum_through_the_processes() {
    let sets = [
        "train.total_env_steps=2000",
        "algo.gradient_steps=50",
        "train.eval_episodes=2",
    ];
    let mut c = Cluster::start("pend", "configs/pendulum/sac.toml", &sets, 1, &[]);
    all_ok(&mut c);
    let (actor, replay, learner) = (
        c.counters("actor-0"),
        c.counters("replay"),
        c.counters("learner"),
    );
    // Nothing lost: every published transition was received and inserted.
    assert_eq!(
        u(&actor, "published"),
        u(&replay, "received"),
        "{actor} {replay}"
    );
    assert_eq!(u(&replay, "received"), u(&replay, "inserted"));
    assert_eq!(replay["per_actor"][0], actor["published"]);
    assert!(u(&learner, "env_steps") <= u(&actor, "published"));
    assert_eq!(u(&replay, "discarded"), 0);
    assert_eq!(
        u(&learner, "sampled"),
        u(&replay, "sampled"),
        "every batch asked was served"
    );
    // Sync: exactly 50 gradient steps at every episode end once replay held a batch (the
    // first 200-step episode is below min_replay = 256).
    assert_eq!(u(&learner, "episodes"), 10);
    assert_eq!(u(&learner, "learner_steps"), 50 * 9, "{learner}");
    assert_eq!(u(&replay, "sampled"), 50 * 9 * 256);
    // The weights advanced and the actor acted with new versions.
    assert_eq!(u(&learner, "weight_version"), 9);
    assert!(u(&actor, "weight_updates") >= 9, "{actor}");
    let rows = episode_rows(&c);
    let col = rows[0].iter().position(|h| h == "weight_version").unwrap();
    let versions: Vec<u64> = rows[1..].iter().map(|r| r[col].parse().unwrap()).collect();
    assert!(
        versions.windows(2).all(|w| w[0] <= w[1]) && *versions.last().unwrap() >= 7,
        "{versions:?}"
    );
    assert!(c.run_dir.join("checkpoint.safetensors").exists());
}

#[test]
fn pick_and_lift_episodes_through_the_processes() {
    let sets = [
        "train.total_env_steps=400",
        "train.eval_episodes=1",
        "algo.min_replay=1",
    ];
    let mut c = Cluster::start("lift", "configs/pick-and-lift/ebe_ac.toml", &sets, 1, &[]);
    all_ok(&mut c);
    let (actor, replay, learner) = (
        c.counters("actor-0"),
        c.counters("replay"),
        c.counters("learner"),
    );
    assert_eq!(u(&actor, "published"), u(&replay, "inserted"));
    let episodes = u(&learner, "episodes");
    assert!(episodes >= 4, "{learner}");
    assert_eq!(
        u(&learner, "learner_steps"),
        50 * episodes,
        "50 steps at every episode end"
    );
    assert!((learner["gradient_steps_per_episode"].as_f64().unwrap() - 50.0).abs() < 1e-9);
}

#[test]
fn the_learnable_profile_through_the_processes_keeps_whole_episodes() {
    // Cartesian actions, expert starts, HER copies and 3-step windows (whose end flags
    // reach back before the last step): replay still inserts every published episode
    // whole, copies included.
    let sets = [
        "train.total_env_steps=600",
        "train.eval_episodes=1",
        "algo.min_replay=1",
        "algo.n_step=3",
        "replay.her_copies=1",
        "curriculum.expert_start_share=0.5",
        "replay.capacity=10000",
    ];
    let mut c = Cluster::start(
        "learnable",
        "configs/learnable/pick-and-lift/sac.toml",
        &sets,
        1,
        &[],
    );
    all_ok(&mut c);
    let (actor, replay, learner) = (
        c.counters("actor-0"),
        c.counters("replay"),
        c.counters("learner"),
    );
    let env_steps = u(&actor, "env_steps");
    assert_eq!(
        u(&actor, "published"),
        2 * env_steps,
        "a copy per step: {actor}"
    );
    assert_eq!(u(&actor, "published"), u(&replay, "inserted"), "{replay}");
    assert_eq!(u(&replay, "discarded"), 0, "{replay}");
    assert!(u(&learner, "episodes") >= 6, "{learner}");
    // Log files get plain text, no terminal colour codes.
    let log = std::fs::read_to_string(c.run_dir.join("logs/learner.log")).unwrap();
    assert!(log.contains("INFO") && !log.contains('\x1b'), "{log}");
}

#[test]
fn a_slow_replay_loses_nothing() {
    // Async mode with the largest backlog: the actor runs far ahead of the learner and
    // floods the transitions service; the replay consumer sleeps 3 ms per slice, so the
    // 64-slice subscriber buffer fills and the publisher must block instead of dropping.
    let sets = [
        "train.total_env_steps=8000",
        "runtime.mode=\"async\"",
        "runtime.max_backlog=256",
        "algo.gradient_steps=1",
        "train.eval_every=0",
        "train.eval_episodes=0",
    ];
    let mut c = Cluster::start(
        "slow",
        "configs/pendulum/sac.toml",
        &sets,
        1,
        &["--slow-us", "3000"],
    );
    all_ok(&mut c);
    let (actor, replay) = (c.counters("actor-0"), c.counters("replay"));
    assert!(u(&actor, "published") >= 8000, "{actor}");
    assert_eq!(
        u(&actor, "published"),
        u(&replay, "received"),
        "{actor} {replay}"
    );
    assert_eq!(u(&replay, "received"), u(&replay, "inserted"));
}

#[test]
fn async_actors_are_accounted_in_send_order_and_held_to_the_ratio() {
    // Two actors in async mode, Pendulum (200-step episodes), a ratio per transition of
    // 32 samples per insert with 256-batches: 25 gradient steps per episode (not the
    // config's 10). Episode ends are accounted in the order they were sent, so neither
    // actor is starved; the backlog bound keeps the actors within one episode each of
    // what the learner trained on, so what they played adds up to the budget.
    let (budget, backlog, actors, length) = (16_000, 1, 2, 200);
    let sets = [
        "train.total_env_steps=16000",
        "runtime.mode=\"async\"",
        "runtime.samples_per_insert=32",
        "algo.batch_size=256",
        "algo.gradient_steps=10",
        "train.eval_every=0",
        "train.eval_episodes=0",
    ];
    let mut c = Cluster::start("async", "configs/pendulum/sac.toml", &sets, actors, &[]);
    all_ok(&mut c);
    let learner = c.counters("learner");
    let played: u64 = (0..actors)
        .map(|a| u(&c.counters(&format!("actor-{a}")), "env_steps"))
        .sum();
    let per_actor: Vec<u64> = tests::u64s(&learner["per_actor_episodes"]);
    let episodes = u(&learner, "episodes");
    assert_eq!(episodes, budget / length, "{learner}");
    assert_eq!(per_actor.iter().sum::<u64>(), episodes, "{learner}");
    assert!(
        per_actor.iter().all(|&n| n >= episodes / 4),
        "every actor accounted: {learner}"
    );
    // Made for the budget: the accounted, those that came after it, and at most the
    // backlog plus the one being played per actor.
    let unaccounted = u(&learner, "unaccounted_env_steps");
    assert!(
        played >= u(&learner, "env_steps") + unaccounted
            && played <= budget + (backlog + 1) * actors as u64 * length,
        "played {played}: {learner}"
    );
    // Per actor (what async promises, docs/runtime.md): no actor plays more than the
    // backlog and the one it is playing beyond what the learner accounted of it.
    for (a, &accounted) in per_actor.iter().enumerate() {
        let played_a = u(&c.counters(&format!("actor-{a}")), "env_steps");
        assert!(
            played_a <= (accounted + backlog + 1) * length,
            "actor {a} played {played_a} env steps, {accounted} episodes accounted: {learner}"
        );
    }
    // Each trained episode got exactly its 25 steps (replay holds min_replay first).
    let steps = u(&learner, "learner_steps");
    assert!(
        steps.is_multiple_of(25) && steps >= 25 * (episodes - 2),
        "{learner}"
    );
}

#[test]
fn lockstep_run_reproduces_train_local() {
    // One actor, backlog 0: each episode acts with the weights its previous episode
    // produced, exactly as train-local does, so episodes and learned weights are equal.
    let sets = [
        "train.total_env_steps=1400",
        "runtime.max_backlog=0",
        "algo.gradient_steps=40",
        "train.eval_episodes=2",
    ];
    let mut c = Cluster::start("lock", "configs/pendulum/ebe_ac.toml", &sets, 1, &[]);
    all_ok(&mut c);
    let mut local = bin("learner");
    local.args([
        "train-local",
        "--config",
        "configs/pendulum/ebe_ac.toml",
        "--run-id",
        "local",
    ]);
    for s in sets {
        local.args(["--set", s]);
    }
    local
        .arg("--set")
        .arg(format!("train.runs_dir=\"{}\"", c.runs_dir.display()));
    let out = run(local, WATCHDOG);
    assert!(out.status.success(), "{}", texts(&out).1);
    let local_dir = c.runs_dir.join("local");
    let read = |d: &std::path::Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(
        String::from_utf8(read(&c.run_dir, "episodes.csv")).unwrap(),
        String::from_utf8(read(&local_dir, "episodes.csv")).unwrap(),
        "same episodes"
    );
    assert_eq!(
        read(&c.run_dir, "updates.csv"),
        read(&local_dir, "updates.csv"),
        "same updates"
    );
    assert_eq!(
        read(&c.run_dir, "checkpoint.safetensors"),
        read(&local_dir, "checkpoint.safetensors"),
        "same weights, optimizer state and counters"
    );
}

#[test]
fn after_kill_9_of_everything_the_next_run_cleans_up_and_starts() {
    let long = ["train.total_env_steps=1000000", "algo.gradient_steps=10"];
    let mut dead = Cluster::start("kill", "configs/pendulum/sac.toml", &long, 1, &[]);
    // Let it get going, then kill every process with SIGKILL.
    std::thread::sleep(Duration::from_secs(3));
    dead.kill_hard();
    assert!(
        !dead.leftover_shm().is_empty(),
        "a killed run leaves shared memory behind"
    );
    // A new run in the same iceoryx2 domain cleans the dead nodes' resources and runs.
    let sets = [
        "train.total_env_steps=1200",
        "algo.gradient_steps=20",
        "train.eval_episodes=1",
    ];
    let mut next = dead.next_in_domain("after", "configs/pendulum/sac.toml", &sets, 1);
    all_ok(&mut next);
    let (actor, replay) = (next.counters("actor-0"), next.counters("replay"));
    assert_eq!(u(&actor, "published"), u(&replay, "inserted"));
}

#[test]
fn replay_never_waits_for_a_learner_that_is_gone_and_a_killed_actor_leaves_counters() {
    // Issue: `replay run` alone waited for ever; with the learner gone, replay took 20 s
    // after SIGTERM and was SIGKILLed; a killed process left no counters.
    let sets = ["runtime.peer_timeout=4"];
    let mut alone = Cluster::replay_alone("alone", "configs/pendulum/sac.toml", &sets);
    let t = std::time::Instant::now();
    let codes = alone.wait(Duration::from_secs(60));
    assert_eq!(codes, [("replay".to_string(), Some(1))], "{}", alone.logs());
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
    assert!(
        alone.logs().contains("no learner started the run"),
        "{}",
        alone.logs()
    );

    let long = [
        "train.total_env_steps=1000000",
        "algo.gradient_steps=10",
        "runtime.peer_timeout=30",
    ];
    let mut run = Cluster::start("gone", "configs/pendulum/sac.toml", &long, 1, &[]);
    std::thread::sleep(Duration::from_secs(5));
    for name in ["learner", "actor-0"] {
        let p = run.process(name);
        let _ = p.kill();
        let _ = p.wait();
    }
    let actor = run.counters("actor-0");
    assert!(
        u(&actor, "published") > 0,
        "the killed actor's counters: {actor}"
    );
    let pid = run.process("replay").id();
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let t = std::time::Instant::now();
    while run.process("replay").try_wait().unwrap().is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "replay still up 10 s after SIGTERM with the learner gone\n{}",
            run.logs()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = run.process("replay").wait().unwrap();
    assert_eq!(status.code(), Some(0), "{}", run.logs());
    assert!(u(&run.counters("replay"), "received") > 0);
}
