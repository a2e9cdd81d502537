//! `learner run`: the learner process of a distributed run. At each episode end an actor
//! reports, the gradient steps on batches requested from the replay process (the same
//! [`Trainer`] as train-local), then the weights for the actors. Runtime code only: the
//! loss math is in `methods/`.
//!
//! Modes (`runtime.mode`): `sync` trains after every episode end in arrival order (actors
//! wait past `runtime.max_backlog`, so the ratio is exactly `gradient_steps` per episode);
//! `async` accounts every pending episode end but trains once per drain, so the ratio
//! drops when the learner falls behind. Both measure the achieved ratio and policy lag.

use crate::train_local::{create_run_dir, TrainReport, Trainer};
use actor::acting::EpisodeSummary;
use common::config::Mode;
use common::cut::Cut;
use common::ipc::UpdateConnections;
use common::ipc::{self, Bus, ControlMsg, EpisodeMsg, Role, SnapshotRequest, WeightsHeader};
use common::policy::PolicyWeights;
use common::transition::EpisodeId;
use common::Config;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// What the learner counted (over the whole run: a resumed learner goes on from its
/// checkpoint's figures).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LearnerCounters {
    pub episodes: u64,
    pub env_steps: u64,
    pub learner_steps: u64,
    pub weight_version: u64,
    /// Gradient steps per episode end achieved.
    pub gradient_steps_per_episode: f64,
    /// Policy lag: the learner's version minus the version an episode acted with.
    pub mean_policy_lag: f64,
    pub max_policy_lag: u64,
    pub policy_lag_sum: u64,
    /// Transitions sampled, and episodes accounted per actor.
    pub sampled: u64,
    pub per_actor_episodes: Vec<u64>,
    /// Actor restarts seen (episodes from a new process generation).
    pub restarts: u64,
    /// Full checkpoints written by this learner process, and the run's resumptions.
    pub checkpoints: u64,
    pub resumed: u64,
    pub wall_seconds: f64,
}

/// The weights message: header and the policies' flat weights back to back.
fn weights_message(policies: &[PolicyWeights], header: &mut WeightsHeader) -> Vec<f32> {
    header.policies = policies.len() as u32;
    let mut payload = Vec::new();
    for (i, p) in policies.iter().enumerate() {
        header.layout_hashes[i] = p.layout.hash();
        header.lengths[i] = p.weights.len() as u64;
        payload.extend_from_slice(&p.weights);
    }
    payload
}

/// Runs the learner of `cfg` until `train.total_env_steps`, then shuts the run down; with
/// `resume`, goes on from the run's latest full checkpoint.
pub fn run(cfg: &Config, resume: bool) -> anyhow::Result<(TrainReport, LearnerCounters)> {
    let start = Instant::now();
    let mut c = LearnerCounters::default();
    let (mut trainer, mut accounted) = if resume {
        let run_dir = cfg.run_dir();
        let checkpoint = Trainer::read_checkpoint(cfg, &run_dir)?;
        let (dir, state) = (checkpoint.dir.clone(), checkpoint.state.clone());
        if !state.runtime.is_null() {
            c = serde_json::from_value(state.runtime)?;
        }
        c.resumed += 1;
        c.checkpoints = 0;
        let trainer = Trainer::resume(cfg, &run_dir, checkpoint)?;
        tracing::info!(episodes = trainer.counters().episodes, from = %dir.display(), "learner: resumed");
        (trainer, state.cut)
    } else {
        (
            Trainer::new(cfg, &create_run_dir(cfg, Some(&cfg.runtime.run_id))?)?,
            Cut::default(),
        )
    };
    c.per_actor_episodes.resize(cfg.runtime.actors as usize, 0);
    ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
    let bus = Bus::open(&cfg.runtime.run_id, "learner")?;
    let episodes = bus.episodes_subscriber()?;
    let client = bus.sample_client()?;
    let snapshots = bus.snapshot_client()?;
    let control = bus.control_publisher()?;
    let listener = bus.listener(Role::Learner)?;
    let wake_actors = bus.notifier(Role::Actors)?;
    let wake_replay = bus.notifier(Role::Replay)?;
    let timeout = Duration::from_secs_f64(cfg.runtime.peer_timeout);

    let max_len: usize = trainer.policies().iter().map(|p| p.weights.len()).sum();
    let weights = bus.weights_publisher(max_len)?;
    let mut header = WeightsHeader::default();
    let publish =
        |trainer: &Trainer, accounted: &Cut, header: &mut WeightsHeader| -> anyhow::Result<()> {
            let t = trainer.counters();
            header.version = t.weight_version;
            header.learner_steps = t.learner_steps;
            header.env_steps = t.env_steps;
            header.episodes = t.episodes;
            header.accounted = *accounted;
            let payload = weights_message(&trainer.policies(), header);
            let sample = weights
                .loan_slice_uninit(payload.len())
                .map_err(|e| anyhow::anyhow!("loan weights: {e:?}"))?;
            let mut sample = sample.write_from_slice(&payload);
            *sample.user_header_mut() = *header;
            sample
                .send()
                .map_err(|e| anyhow::anyhow!("send weights: {e:?}"))?;
            let _ = wake_actors.notify();
            Ok(())
        };
    // A full checkpoint: replay saves the transitions of the accounted episodes, then the
    // learner its state beside them.
    let save_full = |trainer: &mut Trainer,
                     accounted: &Cut,
                     c: &mut LearnerCounters|
     -> anyhow::Result<()> {
        let episodes = trainer.counters().episodes;
        let pending = snapshots
            .send_copy(SnapshotRequest {
                checkpoint: episodes,
                cut: *accounted,
            })
            .map_err(|e| anyhow::anyhow!("send snapshot request: {e:?}"))?;
        let _ = wake_replay.notify();
        let done = await_replay(
            &bus,
            &listener,
            timeout,
            &format!("replay did not save its buffer for checkpoint {episodes}"),
            || {
                Ok(pending
                    .receive()
                    .map_err(|e| anyhow::anyhow!("receive snapshot response: {e:?}"))?
                    .map(|r| *r.payload()))
            },
        )?;
        anyhow::ensure!(
            done.ok == 1,
            "learner: replay could not save its buffer for checkpoint {episodes} (see logs/replay.log)"
        );
        c.checkpoints += 1;
        c.wall_seconds = start.elapsed().as_secs_f64();
        trainer.save_checkpoint(accounted, serde_json::to_value(&*c)?)?;
        Ok(())
    };
    publish(&trainer, &accounted, &mut header)?;
    ipc::publish_copy(
        &control,
        ControlMsg {
            command: ControlMsg::START,
            _pad: 0,
        },
        0,
        Duration::ZERO,
        &|| false,
    )?;

    let mut pending: VecDeque<EpisodeMsg> = VecDeque::new();
    let mut silence = Silence::new(cfg.runtime.actors as usize, timeout);
    let mut stalled = None;
    let result = (|| -> anyhow::Result<()> {
        while !trainer.done() {
            if bus.terminated() {
                tracing::info!("learner: interrupted, saving the run as it stands");
                break;
            }
            while let Some(s) = episodes
                .receive()
                .map_err(|e| anyhow::anyhow!("receive episodes: {e:?}"))?
            {
                pending.push_back(*s.payload());
            }
            if pending.is_empty() {
                // A (re)started actor gets the newest weights and the start command from
                // the services' history once the publishers see it.
                let _ = weights.update_connections();
                let _ = control.update_connections();
                if let Some(who) = silence.check() {
                    // Nothing to train on and no actor talks: save, then stop naming them.
                    tracing::error!("learner: {who}: saving the run and stopping");
                    stalled = Some(who);
                    break;
                }
                ipc::wait(&listener, Duration::from_millis(100));
                continue;
            }
            // Sync: one episode end at a time; async: all pending, training once.
            let take = match cfg.runtime.mode {
                Mode::Sync => 1,
                Mode::Async => pending.len(),
            };
            for k in 0..take {
                let msg = pending.pop_front().expect("pending episode");
                let a = msg.actor as usize;
                anyhow::ensure!(
                    a < cfg.runtime.actors as usize,
                    "episode from unknown actor {a}"
                );
                silence.heard(a);
                // A restarted actor (new generation) counts its episodes from zero; the
                // episode its dead process had not finished was lost with it.
                let before = accounted;
                if accounted.add(EpisodeId {
                    actor: msg.actor,
                    generation: msg.generation as u8,
                    episode: msg.episode,
                }) {
                    c.restarts += 1;
                    tracing::warn!(
                        "actor {a} restarted (generation {}): {} episodes of generation {} are accounted, any unfinished one was dropped with its process",
                        msg.generation,
                        before.episodes[a],
                        before.generations[a]
                    );
                }
                c.per_actor_episodes[a] += 1;
                let lag = trainer.counters().weight_version - msg.weight_version;
                c.policy_lag_sum += lag;
                c.max_policy_lag = c.max_policy_lag.max(lag);
                let train = k + 1 == take;
                let mut sampler = Sampler {
                    bus: &bus,
                    client: &client,
                    listener: &listener,
                    wake_replay: &wake_replay,
                    batch: trainer.replay_batch_size(),
                    timeout,
                    after: accounted,
                    remaining: cfg.algo.gradient_steps,
                    pending: None,
                };
                let replay_len = (trainer.counters().env_steps as usize + msg.length as usize)
                    .min(cfg.replay.capacity);
                trainer.episode_end(
                    msg.actor,
                    &EpisodeSummary::from(&msg),
                    replay_len,
                    train,
                    |batch| {
                        sampler.next(batch)?;
                        c.sampled += batch.len() as u64;
                        Ok(())
                    },
                )?;
                if trainer.done() {
                    break;
                }
            }
            // Checkpoint before the new weights go out: in lockstep no actor has started
            // an episode past the checkpoint yet.
            if trainer.checkpoint_due() {
                save_full(&mut trainer, &accounted, &mut c)?;
            }
            publish(&trainer, &accounted, &mut header)?;
        }
        // The end of the run, an interruption or silent actors: save it as it stands.
        if trainer.checkpoint_pending() {
            save_full(&mut trainer, &accounted, &mut c)?;
        }
        Ok(())
    })();
    let result = result.and_then(|()| match stalled {
        Some(who) => Err(anyhow::anyhow!(
            "learner: {who} (stopped or stalled?): the run is saved as it stood; go on with --resume"
        )),
        None => Ok(()),
    });
    // Whatever happened, tell every process the run is over.
    let _ = ipc::publish_copy(
        &control,
        ControlMsg {
            command: ControlMsg::SHUTDOWN,
            _pad: 0,
        },
        0,
        Duration::ZERO,
        &|| false,
    );
    let _ = wake_actors.notify();
    let _ = wake_replay.notify();
    result?;

    let t = trainer.counters();
    c.episodes = t.episodes;
    c.env_steps = t.env_steps;
    c.learner_steps = t.learner_steps;
    c.weight_version = t.weight_version;
    c.gradient_steps_per_episode = t.learner_steps as f64 / t.episodes.max(1) as f64;
    c.mean_policy_lag = c.policy_lag_sum as f64 / t.episodes.max(1) as f64;
    let report = trainer.finish()?;
    c.wall_seconds = start.elapsed().as_secs_f64();
    Ok((report, c))
}

/// When each actor's last episode arrived: warns, at most every [`SILENCE_WARNING`], about
/// an actor silent for longer than that, and names the silent ones once no actor has sent
/// an episode for the peer timeout.
struct Silence {
    last: Vec<Instant>,
    timeout: Duration,
    warned: Instant,
}

/// How long an actor may be silent before the learner warns about it.
const SILENCE_WARNING: Duration = Duration::from_secs(10);

impl Silence {
    fn new(actors: usize, timeout: Duration) -> Self {
        let now = Instant::now();
        Self {
            last: vec![now; actors],
            timeout,
            warned: now,
        }
    }

    fn heard(&mut self, actor: usize) {
        self.last[actor] = Instant::now();
    }

    /// The silent actors, named with how long each has been silent.
    fn silent(&self, longer_than: Duration) -> Vec<String> {
        self.last
            .iter()
            .enumerate()
            .filter(|(_, t)| t.elapsed() > longer_than)
            .map(|(a, t)| format!("actor {a} ({:.0} s)", t.elapsed().as_secs_f64()))
            .collect()
    }

    /// While the learner waits for an episode: `Some(message)` once every actor has been
    /// silent for the peer timeout; a warning before that.
    fn check(&mut self) -> Option<String> {
        let newest = self
            .last
            .iter()
            .max()
            .map_or(Duration::ZERO, |t| t.elapsed());
        if newest >= self.timeout {
            return Some(format!(
                "no episode for {:.0} s (runtime.peer_timeout) from {}",
                self.timeout.as_secs_f64(),
                self.silent(Duration::ZERO).join(", ")
            ));
        }
        let silent = self.silent(SILENCE_WARNING);
        if !silent.is_empty() && self.warned.elapsed() >= SILENCE_WARNING {
            self.warned = Instant::now();
            tracing::warn!(
                "learner: waiting for episodes: silent {}; the run is saved and stopped after {:.0} s without any",
                silent.join(", "),
                self.timeout.as_secs_f64()
            );
        }
        None
    }
}

/// How long a wait for replay may go on after SIGINT / SIGTERM: a live replay keeps serving
/// while it shuts down and answers within milliseconds (a 1e6-transition snapshot: ~1 s).
const INTERRUPTED_PATIENCE: Duration = Duration::from_secs(5);

/// Polls `receive` for replay's answer, sleeping on the learner's wake-up event between
/// polls; fails (saying `what` did not come) after `timeout`, or [`INTERRUPTED_PATIENCE`]
/// after an interruption.
fn await_replay<T>(
    bus: &Bus,
    listener: &ipc::Listener,
    timeout: Duration,
    what: &str,
    mut receive: impl FnMut() -> anyhow::Result<Option<T>>,
) -> anyhow::Result<T> {
    let since = Instant::now();
    loop {
        if let Some(answer) = receive()? {
            return Ok(answer);
        }
        let waited = since.elapsed();
        anyhow::ensure!(waited < timeout, "learner: {what} for {timeout:?}");
        anyhow::ensure!(
            !(bus.terminated() && waited > INTERRUPTED_PATIENCE),
            "learner: interrupted, and {what} for {INTERRUPTED_PATIENCE:?}"
        );
        ipc::wait(listener, Duration::from_millis(2));
    }
}

/// Fetches the batches of one update block from replay, one request ahead: the next
/// batch is asked for before the current one is trained on, so replay samples while the
/// learner computes. Requests are served in order from replay's one seeded stream, so
/// the batches are the same as without the overlap.
struct Sampler<'a> {
    bus: &'a Bus,
    client: &'a ipc::SampleClient,
    listener: &'a ipc::Listener,
    wake_replay: &'a ipc::Notifier,
    batch: usize,
    timeout: Duration,
    /// Replay must hold these episodes (all accounted up to this episode end) first.
    after: Cut,
    /// Batches of this block still to hand out, and the request in flight.
    remaining: u32,
    pending: Option<ipc::PendingSample>,
}

impl Sampler<'_> {
    fn send(&mut self) -> anyhow::Result<()> {
        let request = ipc::SampleRequest {
            batch: self.batch as u32,
            _pad: 0,
            after: self.after,
        };
        let pending = self
            .client
            .send_copy(request)
            .map_err(|e| anyhow::anyhow!("send sample request: {e:?}"))?;
        let _ = self.wake_replay.notify();
        self.pending = Some(pending);
        Ok(())
    }

    /// The next batch of the block into `out`.
    fn next(&mut self, out: &mut Vec<common::Transition>) -> anyhow::Result<()> {
        if self.pending.is_none() {
            self.send()?;
        }
        let pending = self.pending.take().expect("a request in flight");
        await_replay(
            self.bus,
            self.listener,
            self.timeout,
            "no sample from replay",
            || {
                Ok(pending
                    .receive()
                    .map_err(|e| anyhow::anyhow!("receive sample response: {e:?}"))?
                    .map(|response| {
                        out.clear();
                        out.extend_from_slice(response.payload());
                    }))
            },
        )?;
        self.remaining = self.remaining.saturating_sub(1);
        if self.remaining > 0 {
            self.send()?;
        }
        Ok(())
    }
}
