//! `bridge bench`: transitions per second from one publisher process, through the
//! actors' bridge, Zenoh over loopback TCP and the learner's bridge, into a subscriber in
//! a second iceoryx2 domain (another shared-memory prefix, as another host would have);
//! and, as the anchor in the same run, the same publisher straight into a subscriber of
//! its own domain. Every process is a real one: the publisher is `replay bench-ipc-peer`,
//! the receiver `bridge bench-receive`.

use common::ipc::{self, Bus, Role};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What `bridge bench --json` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BridgeBench {
    pub transition_bytes: usize,
    pub transitions: u64,
    /// The anchor: one publisher into a subscriber of the same domain.
    pub local_per_s: f64,
    pub local_lost: u64,
    /// Across the two bridges.
    pub bridged_per_s: f64,
    pub bridged_lost: u64,
    pub bridged_mb_per_s: f64,
    /// bridged_per_s / local_per_s.
    pub ratio: f64,
}

impl std::fmt::Display for BridgeBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "across the bridge: {:.3e} transitions/s ({:.0} MB/s, {} lost); one host: {:.3e}/s ({} lost); ratio {:.3}",
            self.bridged_per_s, self.bridged_mb_per_s, self.bridged_lost, self.local_per_s, self.local_lost, self.ratio
        )
    }
}

/// What `bridge bench-receive` prints.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Received {
    pub received: u64,
    pub gaps: u64,
    pub seconds: f64,
}

/// The receiving end: counts `count` transitions from the run's `transitions` service
/// (checking each publisher's steps run 0, 1, 2, ...) within `within`.
pub fn receive(cfg: &common::Config, count: u64, within: Duration) -> anyhow::Result<Received> {
    ipc::setup(Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(&cfg.runtime.run_id, "", "bench-receive")?;
    let sub = bus.transitions_subscriber()?;
    let listener = bus.listener(Role::Replay)?;
    let mut next = [0u32; common::cut::MAX_ACTORS];
    let (mut received, mut gaps) = (0u64, 0u64);
    let mut first: Option<Instant> = None;
    let deadline = Instant::now() + within;
    while received < count && Instant::now() < deadline && !bus.terminated() {
        let mut any = false;
        while let Some(sample) = sub.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            first.get_or_insert_with(Instant::now);
            for t in sample.payload() {
                let a = (t.actor as usize).min(next.len() - 1);
                gaps += u64::from(t.step != next[a]);
                next[a] = t.step + 1;
            }
            received += sample.payload().len() as u64;
            any = true;
        }
        if !any {
            ipc::wait(&listener, Duration::from_millis(5));
        }
    }
    Ok(Received {
        received,
        gaps,
        seconds: first.map_or(f64::INFINITY, |t| t.elapsed().as_secs_f64()),
    })
}

/// The config flags of one bench process: its domain (iceoryx2 config), the run id, and a
/// runs directory of its own.
fn config_args(domain: &Path, run_id: &str, runs: &Path) -> Vec<String> {
    [
        format!("runtime.iceoryx2_config={:?}", domain.display().to_string()),
        format!("runtime.run_id={run_id:?}"),
        format!("train.runs_dir={:?}", runs.display().to_string()),
        "runtime.peer_timeout=30.0".to_string(),
    ]
    .into_iter()
    .flat_map(|s| ["--set".to_string(), s])
    .collect()
}

fn spawn(exe: &Path, args: &[String]) -> anyhow::Result<Child> {
    Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| anyhow::anyhow!("starting {}: {e}", exe.display()))
}

/// Waits for the receiver and reads what it printed.
fn received(child: Child) -> anyhow::Result<Received> {
    let out = child.wait_with_output()?;
    anyhow::ensure!(
        out.status.success(),
        "bench-receive failed ({})",
        out.status
    );
    Ok(serde_json::from_slice(&out.stdout)?)
}

/// Stops a bridge as a terminal would and waits for it.
fn stop(mut child: Child) {
    // SAFETY: kill(2) on the pid of a child this process started and still owns.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let _ = child.wait();
}

/// A free TCP port on loopback.
fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The two iceoryx2 domains: this project's config and the second host's.
fn domains() -> (PathBuf, PathBuf) {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    (
        configs.join("iceoryx2.toml"),
        configs.join("iceoryx2-second-host.toml"),
    )
}

pub fn run(transitions: u64) -> anyhow::Result<BridgeBench> {
    let me = std::env::current_exe()?;
    let replay = me.with_file_name("replay");
    anyhow::ensure!(
        replay.exists(),
        "{}: not built (cargo build --release -p replay)",
        replay.display()
    );
    let (a, b) = domains();
    let pid = std::process::id();
    let runs = std::env::temp_dir().join(format!("ebe-bridge-bench-{pid}"));
    let count = transitions.to_string();
    let publish = |domain: &Path, run: &str| -> anyhow::Result<Child> {
        let mut args = vec!["bench-ipc-peer".to_string()];
        args.extend(config_args(domain, run, &runs));
        args.extend(["--role", "publish", "--count", &count, "--index", "0"].map(String::from));
        spawn(&replay, &args)
    };
    let receiver = |domain: &Path, run: &str| -> anyhow::Result<Child> {
        let mut args = vec!["bench-receive".to_string(), "--count".into(), count.clone()];
        args.extend(config_args(domain, run, &runs));
        spawn(&me, &args)
    };

    // The anchor: one domain, no bridge.
    let run_local = format!("bench-bridge-{pid}-local");
    let rx = receiver(&a, &run_local)?;
    let tx = publish(&a, &run_local)?;
    let local = received(rx)?;
    let _ = tx.wait_with_output();

    // Across: publisher and actors' bridge in domain a, learner's bridge and receiver in b.
    let run_id = format!("bench-bridge-{pid}");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let rx = receiver(&b, &run_id)?;
    let bridge = |domain: &Path, side: &str, flag: &str| -> anyhow::Result<Child> {
        let mut args = vec![
            "run".to_string(),
            "--side".into(),
            side.into(),
            "--host".into(),
            format!("bench-{side}"),
        ];
        args.extend([flag.to_string(), endpoint.clone()]);
        args.extend(config_args(domain, &run_id, &runs));
        spawn(&me, &args)
    };
    let learner_bridge = bridge(&b, "learner", "--listen")?;
    let actors_bridge = bridge(&a, "actors", "--connect")?;
    let tx = publish(&a, &run_id)?;
    let across = received(rx);
    let _ = tx.wait_with_output();
    stop(actors_bridge);
    stop(learner_bridge);
    let _ = std::fs::remove_dir_all(&runs);
    let across = across?;

    let rate = |r: &Received| r.received as f64 / r.seconds;
    let lost = |r: &Received| transitions - r.received + r.gaps;
    let bytes = std::mem::size_of::<common::Transition>();
    Ok(BridgeBench {
        transition_bytes: bytes,
        transitions,
        local_per_s: rate(&local),
        local_lost: lost(&local),
        bridged_per_s: rate(&across),
        bridged_lost: lost(&across),
        bridged_mb_per_s: rate(&across) * bytes as f64 / 1e6,
        ratio: rate(&across) / rate(&local),
    })
}
