//! `replay run`: the replay process. Owns the FIFO buffer, inserts every transition the
//! actors publish, and answers the learner's sample requests with one batch each, written
//! straight into the response's shared memory.

use crate::ReplayBuffer;
use common::ipc::{self, Bus, ControlMsg, IpcError, Role};
use common::{seeds, Config, Transition};
use std::time::{Duration, Instant};

/// How long the replay process keeps serving after a termination signal.
const SIGNAL_GRACE: Duration = Duration::from_secs(20);

/// What the replay process counted; `inserted - len` were evicted (FIFO), nothing else
/// leaves the buffer.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ReplayCounters {
    pub received: u64,
    pub inserted: u64,
    pub sampled: u64,
    pub requests: u64,
    pub len: usize,
    /// Per actor, transitions received.
    pub per_actor: Vec<u64>,
}

/// Serves the run of `cfg` until the learner's shutdown (or a termination signal).
/// `slow` adds a delay per received slice (for the slow-consumer test).
pub fn run(cfg: &Config, slow: Duration) -> anyhow::Result<ReplayCounters> {
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(&cfg.runtime.run_id, "replay")?;
    ipc::cleanup_stale(&bus);
    let transitions = bus.transitions_subscriber()?;
    let server = bus.sample_server(cfg.algo.batch_size)?;
    let control = bus.control_subscriber()?;
    let listener = bus.listener(Role::Replay)?;
    let wake_learner = bus.notifier(Role::Learner)?;
    let mut buffer = ReplayBuffer::<Transition>::new(cfg.replay.capacity);
    let mut rng = seeds::replay_stream(cfg.run.seed);
    let mut c = ReplayCounters {
        per_actor: vec![0; cfg.runtime.actors as usize],
        ..Default::default()
    };
    let mut batch = Vec::with_capacity(cfg.algo.batch_size);
    let timeout = Duration::from_secs_f64(cfg.runtime.peer_timeout);

    let drain = |buffer: &mut ReplayBuffer<Transition>,
                 c: &mut ReplayCounters|
     -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(sample) = transitions.receive().map_err(|e| IpcError {
            what: "receive transitions".into(),
            detail: format!("{e:?}"),
        })? {
            for t in sample.payload() {
                buffer.push(*t);
                if let Some(a) = c.per_actor.get_mut(t.actor as usize) {
                    *a += 1;
                }
            }
            n += sample.payload().len();
            if !slow.is_zero() {
                std::thread::sleep(slow);
            }
        }
        c.received += n as u64;
        c.inserted += n as u64;
        Ok(n)
    };

    let mut signalled: Option<Instant> = None;
    loop {
        drain(&mut buffer, &mut c)?;
        while let Some(request) = server
            .receive()
            .map_err(|e| anyhow::anyhow!("receive sample request: {e:?}"))?
        {
            let want = *request.payload();
            // The episode that triggered this update must be in the buffer first.
            let since = Instant::now();
            while c.inserted < want.min_inserted {
                if drain(&mut buffer, &mut c)? == 0 {
                    anyhow::ensure!(
                        since.elapsed() < timeout,
                        "replay: {} transitions inserted, the learner needs {}: actors silent for {timeout:?}",
                        c.inserted,
                        want.min_inserted
                    );
                    ipc::wait(&listener, Duration::from_millis(5));
                }
            }
            buffer.sample_into(&mut rng, want.batch as usize, &mut batch);
            let response = request
                .loan_slice_uninit(batch.len())
                .map_err(|e| anyhow::anyhow!("loan sample response: {e:?}"))?;
            response
                .write_from_slice(&batch)
                .send()
                .map_err(|e| anyhow::anyhow!("send sample response: {e:?}"))?;
            let _ = wake_learner.notify();
            c.sampled += batch.len() as u64;
            c.requests += 1;
        }
        let mut shutdown = false;
        while let Some(m) = control
            .receive()
            .map_err(|e| anyhow::anyhow!("receive control: {e:?}"))?
        {
            shutdown |= m.command == ControlMsg::SHUTDOWN;
        }
        // On SIGINT / SIGTERM keep serving until the learner, which finishes its update
        // block and saves the run, says shutdown (or the grace period ends).
        if bus.terminated() && signalled.is_none() {
            signalled = Some(Instant::now());
        }
        if shutdown || signalled.is_some_and(|t| t.elapsed() > SIGNAL_GRACE) {
            drain(&mut buffer, &mut c)?;
            break;
        }
        ipc::wait(&listener, Duration::from_millis(100));
    }
    c.len = buffer.len();
    Ok(c)
}
