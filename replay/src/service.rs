//! `replay run`: the replay process. Owns the FIFO buffer, inserts every episode the
//! actors publish (whole episodes only), answers the learner's sample requests with one
//! batch each, written straight into the response's shared memory, and saves the buffer
//! into the learner's checkpoints when asked.

use crate::episodes::Assembler;
use crate::{snapshot, ReplayBuffer};
use common::cut::Cut;
use common::ipc::{self, Bus, ControlMsg, IpcError, Role, SnapshotDone};
use common::{checkpoints, seeds, Config, Transition};
use std::time::{Duration, Instant};

/// How long the replay process keeps serving after a termination signal at most.
/// After the shutdown, replay takes what still arrives until none came for
/// `SHUTDOWN_QUIET`, for at most `SHUTDOWN_DRAIN`.
const SHUTDOWN_QUIET: Duration = Duration::from_millis(300);
const SHUTDOWN_DRAIN: Duration = Duration::from_secs(2);
const SIGNAL_GRACE: Duration = Duration::from_secs(20);
/// After a termination signal, how long the learner may stay silent before replay takes it
/// for gone and ends (a live learner finishing its update block asks every few ms).
const SIGNAL_LEARNER_SILENCE: Duration = Duration::from_secs(3);

/// What the replay process counted; `inserted - len` were evicted (FIFO), and
/// `discarded` were the steps of episodes that never completed (an actor killed between
/// two slices); nothing else leaves the buffer.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ReplayCounters {
    pub received: u64,
    pub inserted: u64,
    pub discarded: u64,
    pub sampled: u64,
    pub requests: u64,
    /// Transitions loaded from the checkpoint of a resumed run, and snapshots written.
    pub restored: u64,
    pub snapshots: u64,
    pub len: usize,
    /// Per actor, transitions received, and inserted (a slice is one actor's).
    pub per_actor: Vec<u64>,
    pub per_actor_inserted: Vec<u64>,
}

/// Serves the run of `cfg` until the learner's shutdown (or a termination signal); with
/// `resume`, from the buffer of the run's latest checkpoint. `slow` adds a delay per
/// received slice (for the slow-consumer test). `launch` is the launch it belongs to.
pub fn run(
    cfg: &Config,
    launch: &str,
    slow: Duration,
    resume: bool,
) -> anyhow::Result<ReplayCounters> {
    let mut c = ReplayCounters {
        per_actor: vec![0; cfg.runtime.actors as usize],
        per_actor_inserted: vec![0; cfg.runtime.actors as usize],
        ..Default::default()
    };
    let (mut buffer, mut rng, inserted) = if resume {
        let path = checkpoints::latest(&cfg.run_dir())?.join("replay.bin");
        let snapshot = snapshot::read(&path)?;
        c.restored = snapshot.transitions.len() as u64;
        tracing::info!(transitions = c.restored, from = %path.display(), "replay: resumed");
        snapshot.into_buffer(cfg.replay.capacity)
    } else {
        (
            ReplayBuffer::<Transition>::new(cfg.replay.capacity),
            seeds::replay_stream(cfg.run.seed),
            Cut::default(),
        )
    };
    let mut episodes = Assembler::new(inserted);
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(&cfg.runtime.run_id, launch, "replay")?;
    ipc::cleanup_stale(&bus);
    let transitions = bus.transitions_subscriber()?;
    let server = bus.sample_server(cfg.algo.batch_size)?;
    let snapshots = bus.snapshot_server()?;
    let control = bus.control_subscriber()?;
    let listener = bus.listener(Role::Replay)?;
    let wake_learner = bus.notifier(Role::Learner)?;
    let mut batch = Vec::with_capacity(cfg.algo.batch_size);
    let timeout = Duration::from_secs_f64(cfg.runtime.peer_timeout);

    let drain = |buffer: &mut ReplayBuffer<Transition>,
                 episodes: &mut Assembler,
                 c: &mut ReplayCounters|
     -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(sample) = transitions.receive().map_err(|e| IpcError {
            what: "receive transitions".into(),
            detail: format!("{e:?}"),
        })? {
            let slice = sample.payload();
            if let Some(a) = slice
                .first()
                .and_then(|t| c.per_actor.get_mut(t.actor as usize))
            {
                *a += slice.len() as u64;
            }
            let r = episodes.accept(slice, buffer);
            if let Some(a) = slice
                .first()
                .and_then(|t| c.per_actor_inserted.get_mut(t.actor as usize))
            {
                *a += r.inserted as u64;
            }
            c.inserted += r.inserted as u64;
            c.discarded += r.discarded as u64;
            n += slice.len();
            if !slow.is_zero() {
                std::thread::sleep(slow);
            }
        }
        c.received += n as u64;
        Ok(n)
    };
    // Waits until every episode of `cut` is in the buffer.
    let wait_for = |cut: &Cut,
                    buffer: &mut ReplayBuffer<Transition>,
                    episodes: &mut Assembler,
                    c: &mut ReplayCounters|
     -> anyhow::Result<()> {
        let since = Instant::now();
        while !episodes.inserted.contains(cut) {
            if drain(buffer, episodes, c)? == 0 {
                anyhow::ensure!(
                    since.elapsed() < timeout,
                    "replay: the learner needs episodes not yet received ({} transitions inserted): actors silent for {timeout:?}",
                    c.inserted
                );
                ipc::wait(&listener, Duration::from_millis(5));
            }
        }
        Ok(())
    };

    let mut signalled: Option<Instant> = None;
    // The learner's last word (a request or a control message) and whether it started the run.
    let mut learner_heard = Instant::now();
    let mut started = false;
    let mut counters_file = common::counters::Periodic::new("replay");
    loop {
        drain(&mut buffer, &mut episodes, &mut c)?;
        while let Some(request) = server
            .receive()
            .map_err(|e| anyhow::anyhow!("receive sample request: {e:?}"))?
        {
            learner_heard = Instant::now();
            let want = *request.payload();
            // The episodes that triggered this update must be in the buffer first.
            wait_for(&want.after, &mut buffer, &mut episodes, &mut c)?;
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
        while let Some(request) = snapshots
            .receive()
            .map_err(|e| anyhow::anyhow!("receive snapshot request: {e:?}"))?
        {
            learner_heard = Instant::now();
            let want = *request.payload();
            wait_for(&want.cut, &mut buffer, &mut episodes, &mut c)?;
            let dir = checkpoints::dir(&cfg.run_dir(), want.checkpoint);
            let written = std::fs::create_dir_all(&dir)
                .map_err(anyhow::Error::from)
                .and_then(|_| snapshot::write(&dir.join("replay.bin"), &buffer, &rng, &want.cut));
            let done = match written {
                Ok(n) => {
                    c.snapshots += 1;
                    SnapshotDone {
                        transitions: n,
                        saved: true,
                        _pad: [0; 7],
                    }
                }
                Err(e) => {
                    tracing::error!(
                        "replay: saving the snapshot in {} failed: {e:#}",
                        dir.display()
                    );
                    SnapshotDone::default()
                }
            };
            request
                .send_copy(done)
                .map_err(|e| anyhow::anyhow!("send snapshot response: {e:?}"))?;
            let _ = wake_learner.notify();
        }
        let mut shutdown = false;
        while let Some(m) = control
            .receive()
            .map_err(|e| anyhow::anyhow!("receive control: {e:?}"))?
        {
            learner_heard = Instant::now();
            started |= *m == ControlMsg::Start;
            shutdown |= *m == ControlMsg::Shutdown;
        }
        // On SIGINT / SIGTERM keep serving until the learner, which finishes its update
        // block and saves the run, says shutdown; a learner that has gone quiet (or is
        // gone) is not waited for.
        if bus.terminated() && signalled.is_none() {
            signalled = Some(Instant::now());
        }
        let quiet = learner_heard.elapsed();
        if shutdown
            || signalled.is_some_and(|t| {
                t.elapsed() > SIGNAL_GRACE || t.elapsed().min(quiet) > SIGNAL_LEARNER_SILENCE
            })
        {
            // What is still on its way (an actors' host's bridge forwards after the
            // learner's end) goes in too: drained until no slice came for a while.
            let (end, mut last) = (Instant::now(), Instant::now());
            loop {
                let before = c.received;
                drain(&mut buffer, &mut episodes, &mut c)?;
                if c.received > before {
                    last = Instant::now();
                }
                if last.elapsed() > SHUTDOWN_QUIET || end.elapsed() > SHUTDOWN_DRAIN {
                    break;
                }
                ipc::wait(&listener, Duration::from_millis(20));
            }
            break;
        }
        // Alone, replay would wait for ever: a learner that never starts the run, or has
        // been silent for twice its own patience with the actors, is gone.
        anyhow::ensure!(
            started || quiet < timeout,
            "replay: no learner started the run within {timeout:?} (runtime.peer_timeout): is `learner run` running for run {}?",
            cfg.runtime.run_id
        );
        anyhow::ensure!(
            quiet < 2 * timeout,
            "replay: no word from the learner for {:?} (twice runtime.peer_timeout): it is gone",
            2 * timeout
        );
        counters_file.tick(cfg, || ReplayCounters {
            len: buffer.len(),
            ..c.clone()
        });
        ipc::wait(&listener, Duration::from_millis(100));
    }
    c.len = buffer.len();
    Ok(c)
}
