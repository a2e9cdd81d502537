//! `replay bench-ipc`: transitions per second from one and from two publishing processes
//! into this process's replay buffer over the real `transitions` service (no-loss settings,
//! slices of 64), and the round trip of a 256-batch sample request from another process.
//! The helper processes are this binary (`replay bench-ipc-peer`).

use crate::ReplayBuffer;
use common::ipc::{self, Bus, Role, SampleRequest, SLICE};
use common::{Config, Transition};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What `replay bench-ipc --json` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IpcBench {
    pub transition_bytes: usize,
    pub slice: usize,
    /// One publisher process: transitions received per second, and how many were lost.
    pub one_publisher_per_s: f64,
    pub one_publisher_lost: u64,
    /// Two publisher processes together.
    pub two_publishers_per_s: f64,
    pub two_publishers_lost: u64,
    /// Round trip of one 256-transition sample request from another process, microseconds.
    pub sample_p50_us: f64,
    pub sample_p99_us: f64,
}

fn peer(cfg_args: &[String], role: &str, count: u64, index: u32) -> anyhow::Result<Child> {
    let exe = std::env::current_exe()?;
    Ok(Command::new(exe)
        .arg("bench-ipc-peer")
        .args(cfg_args)
        .args([
            "--role",
            role,
            "--count",
            &count.to_string(),
            "--index",
            &index.to_string(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()?)
}

/// Receives `expected` transitions from `publishers` peer processes; returns (rate, lost).
fn receive_phase(
    cfg_args: &[String],
    bus: &Bus,
    publishers: u32,
    per_publisher: u64,
) -> anyhow::Result<(f64, u64)> {
    let sub = bus.transitions_subscriber()?;
    let listener = bus.listener(Role::Replay)?;
    let mut buffer = ReplayBuffer::<Transition>::new(1000);
    let mut children: Vec<Child> = (0..publishers)
        .map(|i| peer(cfg_args, "publish", per_publisher, i))
        .collect::<anyhow::Result<_>>()?;
    let expected = per_publisher * publishers as u64;
    let mut received = 0u64;
    let mut next_seq = vec![0u32; publishers as usize];
    let mut gaps = 0u64;
    let mut first: Option<Instant> = None;
    let deadline = Instant::now() + Duration::from_secs(120);
    while received < expected && Instant::now() < deadline {
        let mut any = false;
        while let Some(sample) = sub.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            first.get_or_insert_with(Instant::now);
            for t in sample.payload() {
                let a = t.actor as usize;
                if t.step != next_seq[a] {
                    gaps += 1;
                }
                next_seq[a] = t.step + 1;
                buffer.push(*t);
            }
            received += sample.payload().len() as u64;
            any = true;
        }
        if !any {
            ipc::wait(&listener, Duration::from_millis(10));
        }
    }
    let seconds = first.map_or(f64::INFINITY, |t| t.elapsed().as_secs_f64());
    for c in children.iter_mut() {
        let _ = c.wait();
    }
    Ok((received as f64 / seconds, expected - received + gaps))
}

pub fn bench_ipc(
    cfg: &Config,
    cfg_args: &[String],
    per_publisher: u64,
) -> anyhow::Result<IpcBench> {
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(&cfg.runtime.run_id, "", "bench-replay")?;
    let (one, one_lost) = receive_phase(cfg_args, &bus, 1, per_publisher)?;
    let (two, two_lost) = receive_phase(cfg_args, &bus, 2, per_publisher)?;

    // Sample latency: this process serves, a peer process asks and times.
    let server = bus.sample_server(256)?;
    let listener = bus.listener(Role::Replay)?;
    let batch: Vec<Transition> = (0..256)
        .map(|i| Transition {
            step: i,
            ..Default::default()
        })
        .collect();
    let mut client = peer(cfg_args, "sample", 2000, 0)?;
    loop {
        let mut any = false;
        while let Some(request) = server.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            let n = request.payload().batch as usize;
            let r = request
                .loan_slice_uninit(n)
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            r.write_from_slice(&batch[..n])
                .send()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            any = true;
        }
        if let Some(status) = client.try_wait()? {
            anyhow::ensure!(status.success(), "sample peer failed");
            break;
        }
        if !any {
            ipc::wait(&listener, Duration::from_micros(200));
        }
    }
    let mut out = String::new();
    std::io::Read::read_to_string(client.stdout.as_mut().expect("stdout"), &mut out)?;
    let lat: serde_json::Value = serde_json::from_str(out.trim())?;
    Ok(IpcBench {
        transition_bytes: std::mem::size_of::<Transition>(),
        slice: SLICE,
        one_publisher_per_s: one,
        one_publisher_lost: one_lost,
        two_publishers_per_s: two,
        two_publishers_lost: two_lost,
        sample_p50_us: lat["p50_us"].as_f64().unwrap_or(f64::NAN),
        sample_p99_us: lat["p99_us"].as_f64().unwrap_or(f64::NAN),
    })
}

/// The helper process: publishes `count` transitions (role "publish"), or times `count`
/// sample requests (role "sample") and prints the percentiles.
pub fn bench_peer(cfg: &Config, role: &str, count: u64, index: u32) -> anyhow::Result<()> {
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(&cfg.runtime.run_id, "", &format!("bench-{role}-{index}"))?;
    match role {
        "publish" => {
            let publisher = bus.transitions_publisher()?;
            let wake = bus.notifier(Role::Replay)?;
            let mut slice = vec![
                Transition {
                    actor: index,
                    ..Default::default()
                };
                SLICE
            ];
            let mut sent = 0u64;
            while sent < count {
                let n = SLICE.min((count - sent) as usize);
                for (k, t) in slice[..n].iter_mut().enumerate() {
                    t.step = (sent + k as u64) as u32;
                }
                ipc::publish_slice(&publisher, &slice[..n], 1, Duration::from_secs(60), &|| {
                    false
                })?;
                let _ = wake.notify();
                sent += n as u64;
            }
        }
        "sample" => {
            let client = bus.sample_client()?;
            let wake = bus.notifier(Role::Replay)?;
            let mut times = Vec::with_capacity(count as usize);
            for _ in 0..count {
                let t0 = Instant::now();
                let pending = client
                    .send_copy(SampleRequest {
                        batch: 256,
                        ..Default::default()
                    })
                    .map_err(|e| anyhow::anyhow!("{e:?}"))?;
                let _ = wake.notify();
                loop {
                    if let Some(r) = pending.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
                        anyhow::ensure!(r.payload().len() == 256, "short batch");
                        break;
                    }
                    std::hint::spin_loop();
                }
                times.push(t0.elapsed().as_secs_f64() * 1e6);
            }
            times.sort_by(|a, b| a.total_cmp(b));
            let p = |q: f64| times[((times.len() - 1) as f64 * q) as usize];
            println!(
                "{}",
                serde_json::json!({"p50_us": p(0.5), "p99_us": p(0.99)})
            );
        }
        other => anyhow::bail!("unknown bench role {other}"),
    }
    Ok(())
}
