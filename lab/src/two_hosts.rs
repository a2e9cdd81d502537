//! `lab two-hosts` (what `deploy/two-hosts.sh` runs): two hosts on one machine, joined by
//! two bridges over TCP. Host "a" runs replay, the learner, actor 0 and the learner's
//! bridge in the project's iceoryx2 domain; host "b" runs actors 1..=N and the actors'
//! bridge in a second domain (`configs/iceoryx2-second-host.toml`: its own root path and
//! shared-memory prefix, as another machine would have). Each host is a `lab launch` of its
//! own, in a process group of its own as two terminals would have; then one JSON line with
//! what crossed the bridge.

use crate::launch::process::{sibling, Exit, Process};
use common::cli::BadInput;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// The flags of `lab two-hosts`.
#[derive(Clone, Debug, clap::Args)]
pub struct TwoHostsArgs {
    /// Print only the JSON line (the launches' output goes to their log).
    #[arg(long)]
    pub json: bool,
    /// Each host in a network namespace of its own, joined by a veth pair (10.231.0.1
    /// and .2), instead of both on loopback (needs `ip netns`, as root).
    #[arg(long)]
    pub netns: bool,
    /// Actors on host b (host a always runs actor 0).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    pub remote: u32,
    /// Passed to both hosts [default: 6,000 env steps of the learnable Pick-and-Lift SAC
    /// config, 2 evaluation episodes] (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The project directory (configs/, runs/); deploy/two-hosts.sh passes its own.
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub project: PathBuf,
}

/// Two network namespaces joined by a veth pair, removed again when dropped.
struct Namespaces {
    a: String,
    b: String,
}

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| BadInput(format!("--netns: ip (iproute2) cannot be run: {e}")))?;
    if !out.status.success() {
        return Err(BadInput(format!(
            "--netns: ip {}: {} (root needed)",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
        .into());
    }
    Ok(())
}

impl Namespaces {
    fn new() -> anyhow::Result<Self> {
        let id = std::process::id();
        let ns = Self {
            a: format!("ebe{id}a"),
            b: format!("ebe{id}b"),
        };
        ip(&["netns", "add", &ns.a])?;
        ip(&["netns", "add", &ns.b])?;
        let (va, vb) = (format!("v{}", ns.a), format!("v{}", ns.b));
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
        for (name, veth, addr) in [(&ns.a, &va, "10.231.0.1/24"), (&ns.b, &vb, "10.231.0.2/24")] {
            ip(&["link", "set", veth, "netns", name])?;
            ip(&["-n", name, "addr", "add", addr, "dev", veth])?;
            ip(&["-n", name, "link", "set", "lo", "up"])?;
            ip(&["-n", name, "link", "set", veth, "up"])?;
        }
        Ok(ns)
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        for name in [&self.a, &self.b] {
            let _ = Command::new("ip").args(["netns", "del", name]).output();
        }
    }
}

/// A free TCP port on loopback.
fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// Runs both hosts to their end; exit code 0 if both succeeded.
pub fn run(a: &TwoHostsArgs) -> anyhow::Result<u8> {
    let project = std::path::absolute(&a.project)?;
    let stop = common::signals::termination_flag()?;
    let namespaces = if a.netns {
        Some(Namespaces::new()?)
    } else {
        None
    };
    let n = a.remote + 1;
    let run_id = format!("two-hosts-{}", crate::launch::local_time());
    let port = free_port()?;
    let endpoint = match namespaces {
        Some(_) => format!("tcp/10.231.0.1:{port}"),
        None => format!("tcp/127.0.0.1:{port}"),
    };
    let (runs_a, runs_b) = (project.join("runs"), project.join("runs/host-b"));
    std::fs::create_dir_all(&runs_a)?;
    let log = runs_a.join(format!("{run_id}.two-hosts.log"));
    if !a.json {
        eprintln!(
            "two hosts over {endpoint}: run {run_id} (host a: {}, host b: {})",
            runs_a.join(&run_id).display(),
            runs_b.join(&run_id).display()
        );
    }
    let mut sets = vec![
        "train.total_env_steps=6000".to_string(),
        "train.eval_episodes=2".to_string(),
    ];
    sets.extend(a.set.iter().cloned());
    let config = project.join("configs/learnable/pick-and-lift/sac.toml");
    let host = |name: &str, ns: Option<&str>| -> anyhow::Result<Command> {
        let lab = sibling("lab")?;
        let mut cmd = match ns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(lab);
                c
            }
            None => Command::new(lab),
        };
        cmd.args(["launch", &n.to_string(), "--config"])
            .arg(&config)
            .args(sets.iter().flat_map(|s| ["--set", s]))
            .args(["--run-id", &run_id, "--host", name, "--project"])
            .arg(&project);
        // Each host's launch in its own process group, as two terminals would have.
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        Ok(cmd)
    };
    let mut cmd_a = host("a", namespaces.as_ref().map(|n| n.a.as_str()))?;
    cmd_a.args(["--actors", "0", "--listen", &endpoint]);
    let mut cmd_b = host("b", namespaces.as_ref().map(|n| n.b.as_str()))?;
    let remote: Vec<String> = (1..n).map(|i| i.to_string()).collect();
    cmd_b
        .arg("--runs")
        .arg(&runs_b)
        .arg("--set")
        .arg(format!(
            "runtime.iceoryx2_config=\"{}\"",
            project.join("configs/iceoryx2-second-host.toml").display()
        ))
        .args(["--actors", &remote.join(","), "--connect", &endpoint]);
    let mut hosts = [
        Process::start(cmd_a, &log, &log)?,
        Process::start(cmd_b, &log, &log)?,
    ];
    let follower = (!a.json).then(|| crate::launch::Follower::log(&log));
    let mut exits: [Option<Exit>; 2] = [None, None];
    let mut forwarded = false;
    while exits.iter().any(Option::is_none) {
        if stop.load(Ordering::Relaxed) && !forwarded {
            // As a terminal's Ctrl-C would reach each host: its whole process group.
            forwarded = true;
            for h in &hosts {
                // SAFETY: kill(2) to the process group of a child this process started.
                unsafe { libc::kill(-(h.pid() as i32), libc::SIGINT) };
            }
        }
        for (h, e) in hosts.iter_mut().zip(exits.iter_mut()) {
            if e.is_none() {
                *e = h.try_wait()?;
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    if let Some(f) = follower {
        f.finish();
    }
    let [code_a, code_b] = exits.map(|e| e.map_or(1, |e| e.0));
    let link = if namespaces.is_some() {
        "netns"
    } else {
        "loopback"
    };
    let line = summary(
        &runs_a.join(&run_id),
        &runs_b.join(&run_id),
        n,
        link,
        code_a,
        code_b,
    );
    println!("{line}");
    Ok(if code_a == 0 && code_b == 0 { 0 } else { 1 })
}

/// One JSON object: published (by host b's actors), forwarded (by host b's bridge),
/// received (by host a's bridge), inserted (by replay, of host b's actors), lost (published
/// minus inserted), transitions_per_s (received by host a's bridge) and env_steps_per_s
/// over the learner's wall time, episodes per actor, and both hosts' exit codes.
fn summary(a: &Path, b: &Path, n: u32, link: &str, code_a: i32, code_b: i32) -> Value {
    let counters = |dir: &Path, name: &str| -> Value {
        std::fs::read_to_string(dir.join("counters").join(format!("{name}.json")))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(json!({}))
    };
    let number = |v: &Value, key: &str| v[key].as_u64().unwrap_or(0);
    let published: u64 = (1..n)
        .map(|i| number(&counters(b, &format!("actor-{i}")), "published"))
        .sum();
    let (bridge_b, bridge_a) = (counters(b, "bridge-b"), counters(a, "bridge-a"));
    let (replay, learner) = (counters(a, "replay"), counters(a, "learner"));
    let inserted: u64 = replay["per_actor_inserted"].as_array().map_or(0, |v| {
        v.iter()
            .skip(1)
            .take(n as usize - 1)
            .filter_map(Value::as_u64)
            .sum()
    });
    let seconds = learner["wall_seconds"].as_f64().unwrap_or(f64::NAN);
    let received = number(&bridge_a, "transitions_received");
    json!({
        "run": a.file_name().map(|s| s.to_string_lossy().into_owned()),
        "link": link,
        "published": published,
        "forwarded": number(&bridge_b, "transitions_forwarded"),
        "received": received,
        "inserted": inserted,
        "lost": published as i64 - inserted as i64,
        "transitions_per_s": received as f64 / seconds,
        "env_steps_per_s": number(&learner, "env_steps") as f64 / seconds,
        "episodes_per_actor": learner["per_actor_episodes"],
        "learner_steps": learner["learner_steps"],
        "exit_a": code_a,
        "exit_b": code_b,
    })
}
