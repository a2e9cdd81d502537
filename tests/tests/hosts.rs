//! Two hosts on one machine (two iceoryx2 domains joined by two bridges over loopback TCP,
//! each host a `deploy/local.sh` launch of its own): what crosses the bridge is all
//! inserted, the learner trains as on one host, and a bridge killed mid-run is named on
//! both sides with nothing the learner accounted lost.

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::{texts, unique, workspace_root};

const WATCHDOG: Duration = Duration::from_secs(240);

fn json(path: std::path::PathBuf) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn n(v: &serde_json::Value, k: &str) -> u64 {
    v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"))
}

/// Kills the process group of `child` and reaps it.
fn kill_group(child: &mut std::process::Child) {
    // SAFETY: kill(2) on the process group of a child this test started in its own group.
    unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
    let _ = child.wait();
}

/// Waits for `child` under the watchdog; returns exit code, stdout, stderr.
fn finish(mut child: std::process::Child, what: &str) -> (Option<i32>, String, String) {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > WATCHDOG {
            kill_group(&mut child);
            panic!("{what} did not finish within {WATCHDOG:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = texts(&out);
    (out.status.code(), stdout, stderr)
}

/// `program args...` from the project root in a process group of its own (as a terminal
/// starts a job), output captured.
fn spawn(program: &str, args: &[&str]) -> std::process::Child {
    tests::script(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("spawn")
}

/// Kills process group `.0` when dropped, so a failed assertion leaves no run going.
struct KillOnDrop(u32);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        // SAFETY: kill(2) on a process group this test started (gone already: no effect).
        unsafe { libc::kill(-(self.0 as i32), libc::SIGKILL) };
    }
}

/// Kills the first process whose command line matches `pattern` with SIGKILL.
fn kill_9(pattern: &str) {
    let out = Command::new("pgrep")
        .args(["-f", pattern])
        .output()
        .unwrap();
    let pid = String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .unwrap_or_else(|| panic!("no process matches {pattern}"))
        .trim()
        .to_string();
    let _ = Command::new("kill").args(["-9", &pid]).status();
}

#[test]
fn two_hosts_lose_nothing_across_the_bridge() {
    two_hosts(&[]);
}

/// The same across two network namespaces joined by a veth pair, where this machine lets
/// the test make them (root; `ip netns`).
#[test]
fn two_hosts_in_network_namespaces_lose_nothing() {
    let probe = format!("ebeprobe{}", std::process::id());
    let made = Command::new("ip").args(["netns", "add", &probe]).status();
    if !made.is_ok_and(|s| s.success()) {
        eprintln!("skipped: this machine does not let the test create network namespaces");
        return;
    }
    let _ = Command::new("ip").args(["netns", "del", &probe]).status();
    two_hosts(&["--netns"]);
}

/// `deploy/two-hosts.sh --json FLAGS`: everything host b's actors published was inserted,
/// and the learner trained as on one host.
fn two_hosts(flags: &[&str]) {
    let mut args = vec!["--json", "--set", "train.total_env_steps=4000"];
    args.extend(flags);
    let child = spawn("deploy/two-hosts.sh", &args);
    let (code, stdout, stderr) = finish(child, "deploy/two-hosts.sh");
    let last = stdout.lines().last().unwrap_or_default();
    let j: serde_json::Value = serde_json::from_str(last)
        .unwrap_or_else(|e| panic!("last line is not JSON ({e}): {stdout}\n{stderr}"));
    let run = workspace_root()
        .join("runs")
        .join(j["run"].as_str().unwrap());
    assert_eq!(code, Some(0), "{j}\n{stderr}\n{}", tests::run_logs(&run));
    let link = if flags.contains(&"--netns") {
        "netns"
    } else {
        "loopback"
    };
    assert_eq!(j["link"], link, "{j}");
    // Everything host b's actors published crossed and went into replay.
    assert!(n(&j, "published") > 0, "{j}");
    assert_eq!(n(&j, "published"), n(&j, "forwarded"), "{j}");
    assert_eq!(n(&j, "forwarded"), n(&j, "received"), "{j}");
    assert_eq!(n(&j, "received"), n(&j, "inserted"), "{j}");
    assert_eq!(j["lost"], 0, "{j}");
    // Every actor, local or remote, contributed episodes, and the learner trained as on one
    // host: algo.gradient_steps (50) at every accounted episode end once replay held a batch.
    let learner = json(run.join("counters/learner.json"));
    let per_actor: Vec<u64> = tests::u64s(&learner["per_actor_episodes"]);
    assert_eq!(per_actor.len(), 3, "{learner}");
    assert!(per_actor.iter().all(|&e| e > 0), "{learner}");
    assert_eq!(per_actor.iter().sum::<u64>(), n(&learner, "episodes"));
    let steps = n(&learner, "learner_steps");
    assert_eq!(steps % 50, 0, "{learner}");
    assert!(steps >= 50 * (n(&learner, "episodes") - 10), "{learner}");
    // Replay took whole episodes only, and its inserts per actor add up.
    let replay = json(run.join("counters/replay.json"));
    assert_eq!(n(&replay, "discarded"), 0, "{replay}");
    let inserted: u64 = tests::u64s(&replay["per_actor_inserted"]).iter().sum();
    assert_eq!(inserted, n(&replay, "inserted"), "{replay}");
    remove_runs(j["run"].as_str().unwrap());
}

/// Removes what a passed test's run left in the project's runs/: both hosts' run
/// directories and the two-hosts log (a failed test keeps them for its message).
fn remove_runs(id: &str) {
    let runs = workspace_root().join("runs");
    std::fs::remove_dir_all(runs.join(id)).ok();
    std::fs::remove_dir_all(runs.join("host-b").join(id)).ok();
    // Host b's runs directory too, once no other test's run is in it.
    std::fs::remove_dir(runs.join("host-b")).ok();
    std::fs::remove_file(runs.join(format!("{id}.two-hosts.log"))).ok();
}

#[test]
fn a_killed_bridge_is_named_on_both_hosts_and_nothing_accounted_is_lost() {
    let id = unique("bridge-kill");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let root = workspace_root();
    let runs_b = root.join("runs/host-b");
    let second = format!(
        "runtime.iceoryx2_config=\"{}\"",
        root.join("configs/iceoryx2-second-host.toml").display()
    );
    let common = [
        "3",
        "--config",
        "configs/pendulum/sac.toml",
        "--run-id",
        &id,
        "--set",
        "train.total_env_steps=200000",
        "--set",
        "runtime.peer_timeout=10.0",
    ];
    let a: Vec<&str> = common
        .iter()
        .copied()
        .chain(["--actors", "0", "--listen", &endpoint, "--host", "a"])
        .collect();
    let b: Vec<&str> = common
        .iter()
        .copied()
        .chain(["--actors", "1,2", "--connect", &endpoint, "--host", "b"])
        .chain(["--runs", runs_b.to_str().unwrap(), "--set", &second])
        .collect();
    let host_a = spawn("deploy/local.sh", &a);
    let mut host_b = spawn("deploy/local.sh", &b);
    let _cleanup = KillOnDrop(host_a.id());
    // Once remote episodes arrive, kill a remote actor: host b restarts it as a new
    // generation, which the learner counts; then kill host b's bridge.
    let run_a = root.join("runs").join(&id);
    let counter = |name: &str, key: &str| {
        std::fs::read_to_string(run_a.join(format!("counters/{name}.json")))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|c| c[key].as_u64())
            .unwrap_or(0)
    };
    let await_counter = |host_b: &mut std::process::Child, name: &str, key: &str, at_least: u64| {
        let start = Instant::now();
        while counter(name, key) < at_least {
            if start.elapsed() > Duration::from_secs(120) {
                kill_group(host_b);
                panic!(
                    "{name}.{key} < {at_least} after 2 min\n{}",
                    tests::run_logs(&run_a)
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    await_counter(&mut host_b, "bridge-a", "episodes_published", 3);
    kill_9(&format!("actor run.*run_id=\"{id}\".*--actor 1 "));
    let restarted = runs_b.join(&id).join("logs/actor-1.g1.log");
    let start = Instant::now();
    while !restarted.exists() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let before = counter("bridge-a", "episodes_published");
    await_counter(&mut host_b, "bridge-a", "episodes_published", before + 3);
    kill_9(&format!("bridge run.*run_id=\"{id}\".*--side actors"));

    let (code_b, _, err_b) = finish(host_b, "host b");
    let (code_a, out_a, err_a) = finish(host_a, "host a");
    // Host b names its dead bridge; host a's bridge names the lost peer and the run stops
    // there, saved.
    assert_eq!(code_b, Some(1), "{err_b}");
    assert!(
        err_b.contains("actor-1 died") && err_b.contains("generation 1"),
        "{err_b}"
    );
    assert!(err_b.contains("bridge died"), "{err_b}");
    assert_eq!(code_a, Some(1), "{err_a}");
    assert!(restarted.exists(), "host b restarted actor 1: {err_b}");
    assert!(
        err_a.contains("bridge failed") && err_a.contains("lost the bridge of host b"),
        "{err_a}\n{}",
        tests::run_logs(&run_a)
    );
    assert!(
        out_a.contains("go on with: deploy/local.sh --resume"),
        "{out_a}"
    );
    // Nothing the learner accounted is lost: replay inserted every env step it trained on
    // (whole episodes only), and no episode was counted twice.
    let (learner, replay, bridge) = (
        json(run_a.join("counters/learner.json")),
        json(run_a.join("counters/replay.json")),
        json(run_a.join("counters/bridge-a.json")),
    );
    assert!(
        n(&replay, "inserted") >= n(&learner, "env_steps"),
        "{learner}\n{replay}"
    );
    assert_eq!(
        learner["restarts"], 1,
        "the remote restart counted: {learner}"
    );
    let per_actor = &learner["per_actor_episodes"];
    let remote = per_actor[1].as_u64().unwrap() + per_actor[2].as_u64().unwrap();
    assert!(remote > 0, "{learner}");
    assert!(
        remote <= n(&bridge, "episodes_published"),
        "each remote episode accounted once: {learner}\n{bridge}"
    );
    assert!(run_a.join("checkpoints/latest").exists());
    remove_runs(&id);
}
