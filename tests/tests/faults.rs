//! Faults through the launcher (`deploy/local.sh`) and the real processes: an actor
//! killed with `kill -9` is restarted and the run goes on; a dead replay stops the whole
//! run and the launcher names it.

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::{texts, unique, workspace_root};

const WATCHDOG: Duration = Duration::from_secs(240);

/// The PID of the process of run `id` whose command line contains `what`.
fn pid_of(id: &str, what: &str) -> Option<u32> {
    let out = Command::new("pgrep")
        .args(["-f", &format!("{what}.*run_id=\"{id}\"")])
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()?
        .trim()
        .parse()
        .ok()
}

fn launch(id: &str, sets: &[&str]) -> std::process::Child {
    launcher(
        &["1", "--config", "configs/pendulum/sac.toml", "--run-id", id],
        sets,
    )
}

/// `deploy/local.sh ARGS --set SETS...`, output captured.
fn launcher(args: &[&str], sets: &[&str]) -> std::process::Child {
    let mut c = tests::script("deploy/local.sh");
    c.args(args)
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c.spawn().expect("launch")
}

/// Waits for `what` of run `id` to appear, then kills it with SIGKILL; if it never
/// appears, stops the run and fails with its logs.
fn kill_when_running(child: &mut std::process::Child, id: &str, what: &str, after: Duration) {
    kill_next(child, id, what, after, None);
}

/// [`kill_when_running`] of a process other than `not` (one killed before); returns the
/// pid killed.
fn kill_next(
    child: &mut std::process::Child,
    id: &str,
    what: &str,
    after: Duration,
    not: Option<u32>,
) -> u32 {
    let start = Instant::now();
    let pid = loop {
        if let Some(p) = pid_of(id, what).filter(|&p| Some(p) != not) {
            break p;
        }
        if start.elapsed() > Duration::from_secs(60) {
            kill_run(child, id);
            panic!(
                "{what} of {id} never started\n{}",
                tests::run_logs(&run_dir(id))
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    std::thread::sleep(after);
    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    pid
}

/// Kills the launcher of run `id` and every process of the run (a failed test's cleanup).
fn kill_run(child: &mut std::process::Child, id: &str) {
    let _ = child.kill();
    for what in ["replay run", "learner run", "actor run"] {
        if let Some(p) = pid_of(id, what) {
            let _ = Command::new("kill").args(["-9", &p.to_string()]).status();
        }
    }
}

fn run_dir(id: &str) -> std::path::PathBuf {
    workspace_root().join("runs").join(id)
}

fn finish(child: std::process::Child, id: &str) -> (Option<i32>, String, String) {
    let start = Instant::now();
    let mut child = child;
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > WATCHDOG {
            kill_run(&mut child, id);
            panic!(
                "run {id} did not finish within {WATCHDOG:?}\n{}",
                tests::run_logs(&run_dir(id))
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = texts(&out);
    (out.status.code(), stdout, stderr)
}

/// Waits until run `id` has written its first full checkpoint; fails with the launcher's
/// output and the run's logs if the launcher ends first or none comes within two minutes.
fn await_first_checkpoint(child: std::process::Child, id: &str) -> std::process::Child {
    await_file(child, id, "checkpoints/latest")
}

/// Waits (2 min at most) until the run's file `name` exists while the launcher runs.
fn await_file(child: std::process::Child, id: &str, name: &str) -> std::process::Child {
    let mut child = child;
    let start = Instant::now();
    while !run_dir(id).join(name).exists() {
        if child.try_wait().unwrap().is_some() {
            let out = child.wait_with_output().unwrap();
            panic!(
                "the launcher ended ({:?}) before {name}: {}\n{}",
                out.status.code(),
                texts(&out).1,
                tests::run_logs(&run_dir(id))
            );
        }
        if start.elapsed() > Duration::from_secs(120) {
            kill_run(&mut child, id);
            panic!("no {name} within 2 min\n{}", tests::run_logs(&run_dir(id)));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

fn json(path: std::path::PathBuf) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

#[test]
fn a_killed_actor_is_restarted_and_the_run_goes_on() {
    let id = unique("fault-actor");
    // The largest backlog: the actor runs far ahead of the learner, so the episodes of a
    // restarted generation arrive long before the learner would account them; restarts
    // count as they arrive.
    let mut child = launch(
        &id,
        &[
            "train.total_env_steps=16000",
            "algo.gradient_steps=100",
            "train.eval_episodes=1",
            "runtime.max_backlog=256",
        ],
    );
    // Three times, well inside the run (~12 s alone): an actor killed once the learner
    // has ended loses nothing and is not restarted.
    let mut killed = None;
    for _ in 0..3 {
        killed = Some(kill_next(
            &mut child,
            &id,
            "actor run",
            Duration::from_millis(1000),
            killed,
        ));
    }
    let (code, _, stderr) = finish(child, &id);
    let dir = run_dir(&id);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("actor-0 died") && stderr.contains("restarting"),
        "{stderr}"
    );
    let (learner, replay) = (
        json(dir.join("counters/learner.json")),
        json(dir.join("counters/replay.json")),
    );
    assert_eq!(learner["restarts"], 3, "{learner}");
    assert!(stderr.contains("generation 3"), "{stderr}");
    assert!(
        learner["env_steps"].as_u64().unwrap() >= 16000,
        "the run reached its end: {learner}"
    );
    // The killed actor's unfinished episode never reached replay (episodes go out at
    // their end; one cut between two slices would be counted as discarded): replay
    // holds whole episodes, at least all those the learner accounted.
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap();
    assert_eq!(
        n(&replay, "received"),
        n(&replay, "inserted") + n(&replay, "discarded"),
        "{replay}"
    );
    assert!(
        n(&replay, "inserted") >= n(&learner, "env_steps"),
        "{replay} {learner}"
    );
    let log = std::fs::read_to_string(dir.join("logs/learner.log")).unwrap();
    assert!(
        (1..=3).all(|g| log.contains(&format!(
            "actor 0 restarted (generation {g} after {}",
            g - 1
        ))),
        "the learner accounts the restart: {log}"
    );
    let restarted = json(dir.join("counters/actor-0-g3.json"));
    assert_eq!(restarted["generation"], 3);
    assert!(
        restarted["episodes"].as_u64().unwrap() >= 1,
        "the restarted actor acted: {restarted}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Kills `what` ("replay run" or "learner run") of a long run: the launcher must stop
/// every process, name the dead one and exit 1.
fn dead_process_stops_the_run(tag: &str, what: &str, name: &str) {
    let id = unique(tag);
    let child = launch(
        &id,
        &["train.total_env_steps=1000000", "algo.gradient_steps=20"],
    );
    // Killed once it has written its counters while running: they stay, whole.
    let counters = format!("counters/{name}.json");
    let mut child = await_file(child, &id, &counters);
    kill_when_running(&mut child, &id, what, Duration::ZERO);
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains(&format!("{name} died")), "{stderr}");
    assert!(json(run_dir(&id).join(&counters)).is_object());
    for what in ["replay run", "learner run", "actor run"] {
        assert!(
            pid_of(&id, what).is_none(),
            "{what} of {id} is still running"
        );
    }
    std::fs::remove_dir_all(run_dir(&id)).ok();
}

#[test]
fn a_dead_replay_stops_the_run_and_is_named() {
    dead_process_stops_the_run("fault-replay", "replay run", "replay");
}

#[test]
fn a_dead_learner_stops_the_run_and_is_named() {
    dead_process_stops_the_run("fault-learner", "learner run", "learner");
}

#[test]
fn a_run_stopped_with_ctrl_c_resumes_as_if_never_stopped() {
    // Lockstep (one actor, backlog 0) makes a distributed run equal to train-local, so the
    // stopped and resumed run can be checked against one that never stopped.
    let id = unique("resume");
    let config = "configs/pendulum/ebe_ac.toml";
    let sets = [
        "train.total_env_steps=12000",
        "ebe.epsilon=[0.4, 0.3, 0.2, 0.1]",
        "runtime.max_backlog=0",
        "algo.gradient_steps=100",
        "train.eval_episodes=2",
        "train.eval_every=8",
        "train.checkpoint_every=5",
    ];
    let root = workspace_root();
    let dir = run_dir(&id);
    let start = Instant::now();
    // Where the time went, shown if the test fails.
    let phase = |what: &str| eprintln!("{what} after {:.1} s", start.elapsed().as_secs_f64());
    let child = launcher(&["--config", config, "--run-id", &id], &sets);
    // Ctrl-C once the first periodic checkpoint is there.
    let child = await_first_checkpoint(child, &id);
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    phase("first checkpoint");
    let (code, _, stderr) = finish(child, &id);
    phase("stopped");
    assert_eq!(code, Some(130), "{stderr}");
    let stopped: serde_json::Value = json(dir.join("report.json"));
    let at = stopped["episodes"].as_u64().unwrap();
    assert!((5..60).contains(&at), "stopped mid-run: {stopped}");
    assert_eq!(
        std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap(),
        format!("{at:010}"),
        "the stop saved the run as it stood"
    );

    let child = launcher(&["--resume", dir.to_str().unwrap()], &[]);
    let (code, stdout, stderr) = finish(child, &id);
    phase("resumed run ended");
    assert_eq!(code, Some(0), "{stderr}");
    // Off a terminal the launcher shows the learner's log (appended to on resume).
    assert!(
        !stdout.contains("interrupted") && stdout.contains("learner: resumed"),
        "the resumed run shows its own log, not the stopped attempt's: {stdout}"
    );
    let learner = json(dir.join("counters/learner.json"));
    assert_eq!(learner["resumed"], 1, "{learner}");
    assert_eq!(learner["episodes"], 60, "{learner}");

    let reference = format!("{id}-ref");
    let mut local = tests::bin("learner");
    local.args(["train-local", "--config", config, "--run-id", &reference]);
    for s in sets {
        local.args(["--set", s]);
    }
    let out = tests::run(local, WATCHDOG);
    phase("train-local reference ended");
    assert!(out.status.success(), "{}", texts(&out).1);
    let ref_dir = root.join("runs").join(&reference);
    tests::assert_same_files(
        &dir,
        &ref_dir,
        &[
            "episodes.csv",
            "updates.csv",
            "eval.csv",
            "checkpoint.safetensors",
        ],
        "the stopped and resumed run against one that never stopped",
    );
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&ref_dir).ok();
}

#[test]
fn a_run_of_two_actors_resumes_and_reaches_its_end() {
    // Not lockstep (each actor may run an episode ahead): the episodes in flight at the
    // stop are left out of the checkpoint and played again; every actor goes on after its
    // own accounted episodes.
    let id = unique("resume2");
    let sets = [
        "train.total_env_steps=16000",
        "algo.gradient_steps=100",
        "train.eval_episodes=1",
        "train.checkpoint_every=10",
    ];
    let dir = run_dir(&id);
    let child = launcher(
        &[
            "2",
            "--config",
            "configs/pendulum/sac.toml",
            "--run-id",
            &id,
        ],
        &sets,
    );
    let child = await_first_checkpoint(child, &id);
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(130), "{stderr}");
    let stopped = json(dir.join("counters/learner.json"));
    let per_actor = |v: &serde_json::Value| -> Vec<u64> {
        v["per_actor_episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect()
    };
    let before = per_actor(&stopped);

    let child = launcher(&["--resume", dir.to_str().unwrap()], &[]);
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(0), "{stderr}");
    let (learner, replay) = (
        json(dir.join("counters/learner.json")),
        json(dir.join("counters/replay.json")),
    );
    assert_eq!(learner["resumed"], 1, "{learner}");
    assert!(learner["env_steps"].as_u64().unwrap() >= 16000, "{learner}");
    let after = per_actor(&learner);
    assert!(
        after.iter().zip(&before).all(|(a, b)| a > b),
        "both actors went on: {before:?} -> {after:?}"
    );
    assert_eq!(
        after.iter().sum::<u64>(),
        learner["episodes"].as_u64().unwrap()
    );
    assert!(replay["restored"].as_u64().unwrap() > 0, "{replay}");
    assert_eq!(replay["discarded"], 0, "{replay}");
    // The episodes CSV holds each episode once: 200 steps each, the env-step column rises.
    let csv = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let steps: Vec<u64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps.len() as u64, learner["episodes"].as_u64().unwrap());
    assert!(steps
        .iter()
        .enumerate()
        .all(|(i, &s)| s == 200 * (i as u64 + 1)));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_live_run_has_one_owner_and_is_left_unharmed() {
    // Issue: resuming a run that was still going rewrote its CSVs under the live learner;
    // launching its id again let the second launch's actor join the first run; any
    // process started with the run's id could join it.
    let id = unique("owned");
    let sets = [
        "train.total_env_steps=1000000",
        "algo.gradient_steps=20",
        "train.eval_episodes=1",
        "train.checkpoint_every=5",
    ];
    let mut child = await_first_checkpoint(launch(&id, &sets), &id);
    let dir = run_dir(&id);
    let mut expect_refused = |out: std::process::Output, what: &str, says: &str| {
        let (_, stderr) = texts(&out);
        if out.status.code() != Some(2) || !stderr.contains(says) {
            kill_run(&mut child, &id);
            panic!(
                "{what}: expected exit 2, {says:?}: {:?}\n{stderr}",
                out.status.code()
            );
        }
    };
    let minute = Duration::from_secs(60);
    let resume = launcher(&["--resume", dir.to_str().unwrap()], &[]);
    expect_refused(
        tests::wait_with_watchdog(resume, minute),
        "a resume of the live run",
        "in use",
    );
    let again = [
        "1",
        "--config",
        "configs/pendulum/sac.toml",
        "--run-id",
        &id,
    ];
    expect_refused(
        tests::wait_with_watchdog(launcher(&again, &sets), minute),
        "the same run id again",
        "exists",
    );
    let mut local = tests::bin("learner");
    local.args(["train-local", "--resume", dir.to_str().unwrap()]);
    expect_refused(
        tests::run(local, minute),
        "train-local --resume of the live run",
        "in use",
    );
    let mut check = tests::bin("learner");
    check.args(["resume-check", dir.to_str().unwrap()]);
    expect_refused(
        tests::run(check, minute),
        "resume-check of the live run",
        "in use",
    );
    // An actor started by hand for the same run id belongs to no launch of it: it never
    // meets the run's services, so it sees no weights and stops after its peer timeout.
    let mut stray = tests::bin("actor");
    stray.args([
        "run",
        "--actor",
        "0",
        "--config",
        "configs/pendulum/sac.toml",
    ]);
    let root = workspace_root();
    for s in sets.iter().map(|s| s.to_string()).chain([
        format!("runtime.run_id=\"{id}\""),
        format!("train.runs_dir=\"{}\"", root.join("runs").display()),
        format!(
            "runtime.iceoryx2_config=\"{}\"",
            root.join("configs/iceoryx2.toml").display()
        ),
        "runtime.peer_timeout=3".into(),
    ]) {
        stray.args(["--set", &s]);
    }
    let out = tests::run(stray, minute);
    let (_, stderr) = texts(&out);
    if out.status.success() || !stderr.contains("no weights from the learner") {
        kill_run(&mut child, &id);
        panic!(
            "a stray actor joined the launch: {:?}\n{stderr}",
            out.status.code()
        );
    }

    // Ctrl-C: the run saves as it stands, with every episode in its CSV, its own only.
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(130), "{stderr}");
    let report = json(dir.join("report.json"));
    let episodes = report["episodes"].as_u64().unwrap();
    let rows = std::fs::read_to_string(dir.join("episodes.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(rows as u64, episodes, "episodes.csv is whole: {report}");
    let learner = json(dir.join("counters/learner.json"));
    assert_eq!(
        learner["per_actor_episodes"],
        serde_json::json!([episodes]),
        "no other launch's actor joined: {learner}"
    );
    // Not a train-local run: `train-local --resume` names it and writes nothing.
    let mut local = tests::bin("learner");
    local.args(["train-local", "--resume", dir.to_str().unwrap()]);
    let out = tests::run(local, minute);
    let (_, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not a train-local checkpoint"), "{stderr}");
    let after = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    assert_eq!(after.lines().count() - 1, rows, "nothing written");
    // The owners are gone, and their lock with them: the run goes on when asked.
    let steps = report["env_steps"].as_u64().unwrap();
    let more = format!("train.total_env_steps={}", steps + 400);
    let child = launcher(&["--resume", dir.to_str().unwrap()], &[&more]);
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(0), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_stalled_actor_is_named_and_the_run_is_saved() {
    // Issue: with the only actor stopped (SIGSTOP), the learner gave up after the peer
    // timeout, the launcher said "learner died" and nothing was saved.
    let id = unique("stalled");
    let mut child = launch(
        &id,
        &[
            "train.total_env_steps=1000000",
            "algo.gradient_steps=20",
            "train.checkpoint_every=100000",
            "runtime.peer_timeout=12",
        ],
    );
    let dir = run_dir(&id);
    // Stop the actor once the learner has trained on a few episodes.
    let start = Instant::now();
    let episodes = || {
        std::fs::read_to_string(dir.join("progress.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|p| p["episodes"].as_u64())
            .unwrap_or(0)
    };
    while episodes() < 3 {
        if start.elapsed() > Duration::from_secs(60) {
            kill_run(&mut child, &id);
            panic!("no episodes within a minute\n{}", tests::run_logs(&dir));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let actor = pid_of(&id, "actor run").expect("the actor runs");
    let _ = Command::new("kill")
        .args(["-STOP", &actor.to_string()])
        .status();
    let (code, _, stderr) = finish(child, &id);
    // The launcher ends it; this only makes sure.
    let _ = Command::new("kill")
        .args(["-KILL", &actor.to_string()])
        .stderr(Stdio::null())
        .status();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("learner failed") && !stderr.contains("learner died"),
        "{stderr}"
    );
    assert!(
        stderr.contains("actor 0") && stderr.contains("saved"),
        "the learner names the silent actor: {stderr}"
    );
    let log = std::fs::read_to_string(dir.join("logs/learner.log")).unwrap();
    assert!(
        log.contains("waiting for episodes: silent actor 0"),
        "it warned while it waited: {log}"
    );
    // The run was saved as it stood and can go on.
    let mut check = tests::bin("learner");
    check.arg("resume-check").arg(&dir);
    let out = tests::run(check, Duration::from_secs(60));
    assert!(out.status.success(), "{}", texts(&out).1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ctrl_c_from_a_terminal_saves_the_run_and_says_how_to_go_on() {
    // Issue: a terminal's Ctrl-C (SIGINT to the whole foreground process group) also
    // killed the launcher's `sleep`, and under `set -e` the launcher exited before the
    // learner had saved: no counters, no results path, no resume hint. A closed terminal
    // (SIGHUP to the whole job) killed every process unsaved.
    for signal in [libc::SIGINT, libc::SIGHUP] {
        stopped_by_a_terminal(signal);
    }
}

/// `deploy/local.sh 1` for Pendulum as run `id`, in a session and process group of its own
/// (as a terminal gives a job), output captured, with `ignored` signals set to be ignored
/// (as `cmd &` in a script or `trap "" INT` pass them on).
fn launch_in_own_session(id: &str, ignored: &'static [i32]) -> std::process::Child {
    let mut c = tests::script("deploy/local.sh");
    c.args(["1", "--config", "configs/pendulum/sac.toml", "--run-id", id])
        .args(["--set", "train.total_env_steps=1000000"])
        .args(["--set", "train.checkpoint_every=5"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: setsid(2) and signal(2) between fork and exec, async-signal-safe.
    unsafe {
        c.pre_exec(move || {
            if libc::setsid() < 0 {
                return Err(std::io::Error::last_os_error());
            }
            for &signal in ignored {
                libc::signal(signal, libc::SIG_IGN);
            }
            Ok(())
        });
    }
    c.spawn().expect("launch")
}

/// A launch in a session of its own, stopped by `signal` to its whole process group.
fn stopped_by_a_terminal(signal: i32) {
    let id = unique("terminal");
    let child = await_first_checkpoint(launch_in_own_session(&id, &[]), &id);
    let pid = child.id() as i32;
    // Never signal a group that is not the launcher's own (it would reach this test).
    assert_eq!(
        unsafe { libc::getpgid(pid) },
        pid,
        "the launcher leads its group"
    );
    unsafe { libc::kill(-pid, signal) };
    let (code, stdout, stderr) = finish(child, &id);
    assert_eq!(code, Some(130), "signal {signal}: {stderr}");
    let dir = run_dir(&id);
    assert!(
        stdout.contains(&format!("results in {}", dir.display()))
            && stdout.contains(&format!(
                "go on with: deploy/local.sh --resume {}",
                dir.display()
            )),
        "{stdout}"
    );
    let learner = json(dir.join("counters/learner.json"));
    let report = json(dir.join("report.json"));
    assert_eq!(
        learner["episodes"], report["episodes"],
        "{learner} {report}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap(),
        format!("{:010}", report["episodes"].as_u64().unwrap()),
        "saved as it stood"
    );
    for what in ["replay run", "learner run", "actor run"] {
        assert!(pid_of(&id, what).is_none(), "{what} is still running");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_full_disk_is_named_and_leaves_no_debris() {
    // Issue: on a full disk replay panicked (exit 101) with an empty log, and 0-byte
    // counter files and a stray replay.tmp were left. /dev/full stands in for the disk:
    // every write to it fails with ENOSPC. It takes the place of replay's stdout, of the
    // temporary file of its first counters and of the first checkpoint's replay.tmp.
    let id = unique("full");
    let dir = run_dir(&id);
    let first = dir.join("checkpoints").join(format!("{:010}", 5));
    for d in [&first, &dir.join("counters"), &dir.join("logs")] {
        std::fs::create_dir_all(d).unwrap();
    }
    for link in [
        first.join("replay.tmp"),
        dir.join("counters/replay.json.tmp"),
        dir.join("logs/replay.out"),
    ] {
        std::os::unix::fs::symlink("/dev/full", link).unwrap();
    }
    let child = launch(
        &id,
        &[
            "train.total_env_steps=1000000",
            "algo.gradient_steps=20",
            "train.checkpoint_every=5",
        ],
    );
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(1), "{stderr}");
    let log = |name: &str| std::fs::read_to_string(dir.join("logs").join(name)).unwrap();
    let (replay, learner) = (log("replay.log"), log("learner.log"));
    assert!(
        replay.contains("No space left on device") && !replay.contains("panicked"),
        "replay names the full disk: {replay}"
    );
    assert!(
        learner.contains("could not save its buffer for checkpoint 5"),
        "{learner}"
    );
    assert!(!first.join("replay.tmp").exists(), "a stray replay.tmp");
    for entry in std::fs::read_dir(dir.join("counters")).unwrap() {
        let path = entry.unwrap().path();
        assert!(
            path.extension().is_some_and(|e| e == "json"),
            "left behind: {}",
            path.display()
        );
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            serde_json::from_str::<serde_json::Value>(&text).is_ok(),
            "{}: {text:?}",
            path.display()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_learner_stopped_by_sigterm_ends_the_run_saved_and_not_as_a_success() {
    // Issue (QA D3): `kill -TERM <learner>` ended a run at 12,600 of 60,000 env steps with
    // exit 0 and no "go on with" line.
    let id = unique("learner-term");
    let mut child = await_first_checkpoint(
        launch(
            &id,
            &["train.total_env_steps=1000000", "train.checkpoint_every=5"],
        ),
        &id,
    );
    let Some(pid) = pid_of(&id, "learner run") else {
        kill_run(&mut child, &id);
        panic!("no learner process for {id}");
    };
    let _ = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let (code, stdout, stderr) = finish(child, &id);
    assert_ne!(code, Some(0), "stopped early is not a success: {stderr}");
    let dir = run_dir(&id);
    assert!(
        stdout.contains(&format!(
            "go on with: deploy/local.sh --resume {}",
            dir.display()
        )),
        "{stdout}\n{stderr}"
    );
    assert!(
        stderr.contains("learner stopped before the end"),
        "{stderr}"
    );
    let report = json(dir.join("report.json"));
    assert!(
        report["env_steps"].as_u64().unwrap() < 1_000_000,
        "{report}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_actor_count_of_a_set_alone_is_the_one_started() {
    // Issue (QA D5): `--set runtime.actors=2` without the positional N started one actor
    // while the learner waited for two.
    let id = unique("set-actors");
    let child = launcher(
        &["--config", "configs/pendulum/sac.toml", "--run-id", &id],
        &["runtime.actors=2", "train.total_env_steps=2000"],
    );
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("2 of 2 actor(s)"), "{stderr}");
    let dir = run_dir(&id);
    for a in 0..2 {
        assert!(
            dir.join(format!("counters/actor-{a}.json")).exists(),
            "actor {a} ran"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ctrl_c_with_stdout_gone_still_exits_130_and_says_how_to_go_on() {
    // Issue (QA D14): `deploy/local.sh ... | tee log` and Ctrl-C: tee dies with the
    // launcher's group, the launcher's summary hit the closed pipe, exit 141, no hint.
    let id = unique("tee");
    let mut child = await_first_checkpoint(launch_in_own_session(&id, &[]), &id);
    // The reader of stdout goes away, as tee does on Ctrl-C.
    drop(child.stdout.take());
    let pid = child.id() as i32;
    assert_eq!(
        unsafe { libc::getpgid(pid) },
        pid,
        "the launcher leads its group"
    );
    unsafe { libc::kill(-pid, libc::SIGINT) };
    let (code, _, stderr) = finish(child, &id);
    assert_eq!(code, Some(130), "{stderr}");
    let dir = run_dir(&id);
    assert!(
        stderr.contains(&format!(
            "go on with: deploy/local.sh --resume {}",
            dir.display()
        )),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_stalled_actor_among_live_ones_is_named() {
    // Issue (QA D13): of two actors, one stopped ~25 s got no warning: the learner trained
    // on the other's episodes and never named it.
    let id = unique("straggler");
    let mut child = launcher(
        &[
            "2",
            "--config",
            "configs/pendulum/sac.toml",
            "--run-id",
            &id,
        ],
        &[
            "train.total_env_steps=1000000",
            "algo.gradient_steps=5",
            "train.checkpoint_every=100000",
        ],
    );
    let dir = run_dir(&id);
    let log = || std::fs::read_to_string(dir.join("logs/learner.log")).unwrap_or_default();
    let start = Instant::now();
    let second = loop {
        let out = Command::new("pgrep")
            .args(["-f", &format!("actor run.*run_id=\"{id}\".*--actor 1 ")])
            .output()
            .unwrap();
        let pid = String::from_utf8_lossy(&out.stdout)
            .lines()
            .next()
            .map(str::to_string);
        if let Some(pid) = pid.filter(|_| log().contains("training")) {
            break pid;
        }
        if start.elapsed() > Duration::from_secs(60) {
            kill_run(&mut child, &id);
            panic!(
                "actor 1 or training never started\n{}",
                tests::run_logs(&dir)
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let _ = Command::new("kill").args(["-STOP", &second]).status();
    let named = Instant::now();
    while !log().contains("silent actor 1") && named.elapsed() < Duration::from_secs(40) {
        std::thread::sleep(Duration::from_millis(200));
    }
    let _ = Command::new("kill").args(["-CONT", &second]).status();
    kill_run(&mut child, &id);
    let _ = child.wait();
    let text = log();
    assert!(
        text.contains("silent actor 1") && text.contains("while the other actors send episodes"),
        "the learner names the stopped actor: {text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_disk_that_fills_up_mid_run_is_named_and_leaves_no_debris() {
    // Issue (QA D10): on a 100 % full disk the learner panicked (exit 101), the launcher
    // said only "learner failed (exit 101)", progress.json.tmp was left and a failed
    // checkpoint left an empty checkpoints/<n>/. A small tmpfs is the disk here.
    let id = unique("fills");
    let disk = std::env::temp_dir().join(format!("ebe-small-disk-{}", std::process::id()));
    std::fs::create_dir_all(&disk).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=3m", "tmpfs"])
        .arg(&disk)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("cannot mount a tmpfs here (not root?): the small-disk case is not run");
        return;
    }
    let runs = disk.to_str().unwrap().to_string();
    let child = launcher(
        &[
            "1",
            "--config",
            "configs/pendulum/sac.toml",
            "--run-id",
            &id,
            "--runs",
            &runs,
        ],
        &[
            "train.total_env_steps=1000000",
            "algo.gradient_steps=5",
            "train.checkpoint_every=5",
            "train.keep_checkpoints=100",
        ],
    );
    let (code, _, stderr) = finish(child, &id);
    let dir = disk.join(&id);
    let mut debris = Vec::new();
    let mut empty_checkpoints = Vec::new();
    fn walk(d: &std::path::Path, debris: &mut Vec<String>, empty: &mut Vec<String>) {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.parent().is_some_and(|q| q.ends_with("checkpoints"))
                    && !p.join("SHA256SUMS").exists()
                {
                    empty.push(p.display().to_string());
                }
                walk(&p, debris, empty);
            } else if p.extension().is_some_and(|x| x == "tmp") {
                debris.push(p.display().to_string());
            }
        }
    }
    walk(&dir, &mut debris, &mut empty_checkpoints);
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).ok();
    let _ = Command::new("umount").arg(&disk).status();
    std::fs::remove_dir_all(&disk).ok();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(!stderr.contains("exit 101"), "no panic: {stderr}");
    assert!(stderr.contains("No space left on device"), "{stderr}");
    assert!(debris.is_empty(), "left behind: {debris:?}");
    assert!(
        empty_checkpoints.is_empty(),
        "incomplete checkpoints: {empty_checkpoints:?}"
    );
    assert!(latest.is_some(), "the last good checkpoint stays: {stderr}");
}

#[test]
fn a_stopped_learner_ends_the_run_within_a_bound() {
    // Issue (QA D2): with the learner stopped (SIGSTOP) replay gave up and exited, and the
    // launcher waited forever, deaf to SIGTERM and SIGINT, nothing saved.
    let id = unique("stopped-learner");
    let child = await_first_checkpoint(
        launch(
            &id,
            &[
                "train.total_env_steps=1000000",
                "train.checkpoint_every=5",
                "runtime.peer_timeout=5",
            ],
        ),
        &id,
    );
    let learner = pid_of(&id, "learner run").expect("the learner runs");
    let _ = Command::new("kill")
        .args(["-STOP", &learner.to_string()])
        .status();
    let (code, stdout, stderr) = finish(child, &id);
    let _ = Command::new("kill")
        .args(["-KILL", &learner.to_string()])
        .stderr(Stdio::null())
        .status();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("the learner did not stop"), "{stderr}");
    let dir = run_dir(&id);
    assert!(
        stdout.contains(&format!(
            "go on with: deploy/local.sh --resume {}",
            dir.display()
        )),
        "{stdout}"
    );
    // The last checkpoint is intact: a resume takes it.
    let mut check = tests::bin("learner");
    check.args(["resume-check", dir.to_str().unwrap()]);
    let out = tests::run(check, Duration::from_secs(60));
    assert!(out.status.success(), "{}", texts(&out).1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_launcher_started_with_sigint_ignored_still_stops_on_ctrl_c() {
    // Issue (QA D4): `trap "" INT; exec deploy/local.sh ...` (or `cmd &` in a script)
    // could not be stopped by SIGINT: a bash trap cannot catch a signal ignored at start.
    // The launcher (`lab launch`) installs its handlers whatever it inherited.
    for signal in [libc::SIGINT, libc::SIGTERM] {
        let id = unique("ignored");
        let ignored = &[libc::SIGINT, libc::SIGTERM, libc::SIGHUP];
        let child = await_first_checkpoint(launch_in_own_session(&id, ignored), &id);
        let pid = child.id() as i32;
        assert_eq!(
            unsafe { libc::getpgid(pid) },
            pid,
            "the launcher leads its group"
        );
        unsafe { libc::kill(-pid, signal) };
        let (code, stdout, stderr) = finish(child, &id);
        assert_eq!(code, Some(130), "signal {signal}: {stderr}");
        assert!(
            stdout.contains("go on with: deploy/local.sh --resume"),
            "signal {signal}: {stdout}"
        );
        let report = json(run_dir(&id).join("report.json"));
        assert_eq!(
            std::fs::read_to_string(run_dir(&id).join("checkpoints/latest")).unwrap(),
            format!("{:010}", report["episodes"].as_u64().unwrap()),
            "signal {signal}: saved as it stood"
        );
        std::fs::remove_dir_all(run_dir(&id)).ok();
    }
}
