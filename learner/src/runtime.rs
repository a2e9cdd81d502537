//! `learner run`: the learner process of a distributed run. At each episode end an actor
//! reports, the gradient steps on batches requested from the replay process (the same
//! [`Trainer`] as train-local), then the weights for the actors. Runtime code only: the
//! loss math is in `methods/`.
//!
//! Episode ends are accounted across actors in the order they were sent, each with its
//! gradient steps, until `train.total_env_steps`; an actor waits while more than
//! `runtime.max_backlog` of its episodes are not trained on (the rate limiter's error
//! buffer), so the ratio holds however fast the actors are. Modes (`runtime.mode`): `sync`
//! publishes new weights after every episode end; `async` after all pending ones, and may
//! set the ratio per transition (`runtime.samples_per_insert`). Both measure the achieved
//! ratio and policy lag.

use crate::checkpoint::Counters;
use crate::run_dir::create_run_dir;
use crate::trainer::{LatestCheckpoint, TrainReport, Trainer};
use actor::acting::EpisodeSummary;
use common::cli::BadInput;
use common::config::Mode;
use common::cut::Cut;
use common::ipc::UpdateConnections;
use common::ipc::{self, Bus, ControlMsg, EpisodeMsg, Role, SnapshotRequest, WeightsHeader};
use common::policy::PolicyWeights;
use common::transition::EpisodeId;
use common::Config;
use std::path::Path;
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
    /// Actor restarts seen (episodes from a new process generation), counted as their
    /// episodes arrive.
    pub restarts: u64,
    /// Episode ends that arrived when the budget was spent or the run stopped: played,
    /// not trained on (at most `runtime.max_backlog` + 1 per actor).
    pub unaccounted_episodes: u64,
    pub unaccounted_env_steps: u64,
    /// Async mode with `runtime.samples_per_insert`: the fraction of a gradient step
    /// carried to the next episode end.
    pub owed_steps: f64,
    /// Full checkpoints written by this learner process, and the run's resumptions.
    pub checkpoints: u64,
    pub resumed: u64,
    pub wall_seconds: f64,
}

impl LearnerCounters {
    /// The trainer's figures `t` and the derived ones, after `wall` s of this process.
    fn settle(&mut self, t: Counters, wall: f64) {
        self.episodes = t.episodes;
        self.env_steps = t.env_steps;
        self.learner_steps = t.learner_steps;
        self.weight_version = t.weight_version;
        self.gradient_steps_per_episode = t.learner_steps as f64 / t.episodes.max(1) as f64;
        self.mean_policy_lag = self.policy_lag_sum as f64 / t.episodes.max(1) as f64;
        self.wall_seconds = wall;
    }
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
/// `resume`, goes on from the run's latest full checkpoint. `launch` is the launch it
/// belongs to.
pub fn run(
    cfg: &Config,
    launch: &str,
    resume: bool,
) -> anyhow::Result<(TrainReport, LearnerCounters)> {
    let start = Instant::now();
    let (mut trainer, mut accounted, mut c) = begin(cfg, resume)?;
    let max_len: usize = trainer.policies().iter().map(|p| p.weights.len()).sum();
    let ports = Ports::open(cfg, launch, max_len)?;
    let mut header = WeightsHeader::default();
    ports.publish(&trainer, &accounted, &mut header)?;
    ipc::publish_copy(
        &ports.control,
        ControlMsg::Start,
        0,
        Duration::ZERO,
        &|| false,
    )?;

    let mut pending: Vec<EpisodeMsg> = Vec::new();
    let mut arrivals = Arrivals::new(cfg.runtime.actors as usize, &accounted, ports.timeout);
    let mut ratio = Ratio::of(cfg, c.owed_steps);
    let mut stalled = None;
    let mut counters_file = common::counters::Periodic::new("learner");
    let result = (|| -> anyhow::Result<()> {
        while !trainer.done() {
            counters_file.tick(cfg, || {
                let mut now = c.clone();
                now.settle(trainer.counters(), start.elapsed().as_secs_f64());
                now
            });
            if ports.bus.terminated() {
                tracing::info!("learner: interrupted, saving the run as it stands");
                break;
            }
            while let Some(s) = ports
                .episodes
                .receive()
                .map_err(|e| anyhow::anyhow!("receive episodes: {e:?}"))?
            {
                let msg = *s.payload();
                c.restarts += arrivals.heard(&msg)?;
                pending.push(msg);
            }
            if pending.is_empty() {
                // A (re)started actor gets the newest weights and the start command from
                // the services' history once the publishers see it.
                let _ = ports.weights.update_connections();
                let _ = ports.control.update_connections();
                if let Some(who) = arrivals.silence.check() {
                    // Nothing to train on and no actor talks: save, then stop naming them.
                    tracing::error!("learner: {who}: saving the run and stopping");
                    stalled = Some(who);
                    break;
                }
                ipc::wait(&ports.listener, Duration::from_millis(100));
                continue;
            }
            arrivals.silence.warn_stragglers();
            // Across actors in the order they were sent (one drain may return one
            // publisher's whole queue first). Sync: one episode end, then new weights;
            // async: every pending one, then new weights once.
            pending.sort_by_key(|m| (m.sent_ns, m.actor));
            let take = match cfg.runtime.mode {
                Mode::Sync => 1,
                Mode::Async => pending.len(),
            };
            for _ in 0..take {
                let msg = pending.remove(0);
                train_on(
                    cfg,
                    &ports,
                    &mut trainer,
                    &mut accounted,
                    &mut c,
                    &mut ratio,
                    &msg,
                )?;
                if trainer.done() {
                    break;
                }
            }
            // Checkpoint before the new weights go out: in lockstep no actor has started
            // an episode past the checkpoint yet.
            if trainer.checkpoint_due() {
                ports.save_full(&mut trainer, &accounted, &mut c, start)?;
            }
            ports.publish(&trainer, &accounted, &mut header)?;
        }
        // The end of the run, an interruption or silent actors: save it as it stands.
        if trainer.checkpoint_pending() {
            ports.save_full(&mut trainer, &accounted, &mut c, start)?;
        }
        Ok(())
    })();
    // Episode ends past the budget (or an interruption): played and in replay, not
    // trained on; counted, so what the actors made adds up.
    while let Ok(Some(s)) = ports.episodes.receive() {
        pending.push(*s.payload());
    }
    c.unaccounted_episodes += pending.len() as u64;
    c.unaccounted_env_steps += pending.iter().map(|m| m.length as u64).sum::<u64>();
    let result = result.and_then(|()| match stalled {
        Some(who) => Err(anyhow::anyhow!(
            "learner: {who} (stopped or stalled?): the run is saved as it stood; go on with --resume"
        )),
        None => Ok(()),
    });
    // Whatever happened, tell every process the run is over.
    ports.shutdown();
    let t = trainer.counters();
    let stopped_early = !trainer.done();
    let outcome = result.and_then(|()| trainer.finish());
    // The final counters, however the run ended, for the launcher's summary (after an
    // error only as far as they can be written: the error may be the full disk itself).
    c.settle(t, start.elapsed().as_secs_f64());
    let written = serde_json::to_string(&c)
        .map_err(anyhow::Error::from)
        .and_then(|json| Ok(cfg.write_counters("learner", &json)?));
    let report = outcome?;
    written?;
    if stopped_early {
        // Interrupted (SIGINT/SIGTERM to this process or its launcher): saved, not done.
        return Err(common::cli::Interrupted(format!(
            "learner: stopped at {} of {} env steps: the run is saved; go on with --resume",
            t.env_steps, cfg.train.total_env_steps
        ))
        .into());
    }
    Ok((report, c))
}

/// The latest full checkpoint of the run in `run_dir`, checked as [`Trainer::read_checkpoint`]
/// does and for this runtime: one of `train-local` holding an episode acted but not trained
/// on is bad input, as the actors would act that episode again.
pub fn read_checkpoint(cfg: &Config, run_dir: &Path) -> anyhow::Result<LatestCheckpoint> {
    let checkpoint = Trainer::read_checkpoint(cfg, run_dir)?;
    if crate::pending::Pending::held_in(&checkpoint.state.runtime) {
        return Err(BadInput(format!(
            "{}: runtime: written by `learner train-local` with an episode acted but not trained on (train.overlap_acting): go on with `learner train-local --resume {}`",
            checkpoint.dir.join("resume.json").display(),
            run_dir.display()
        ))
        .into());
    }
    Ok(checkpoint)
}

/// The trainer, the accounted episodes and the counters a run starts from: new, or its
/// latest full checkpoint's.
fn begin(cfg: &Config, resume: bool) -> anyhow::Result<(Trainer, Cut, LearnerCounters)> {
    let mut c = LearnerCounters::default();
    let (trainer, accounted) = if resume {
        let run_dir = cfg.run_dir();
        let checkpoint = read_checkpoint(cfg, &run_dir)?;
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
    Ok((trainer, accounted, c))
}

/// Accounts the episode end `msg` (in send order) and trains on it: its gradient steps
/// on batches from replay, the counters, the policy lag.
fn train_on(
    cfg: &Config,
    ports: &Ports,
    trainer: &mut Trainer,
    accounted: &mut Cut,
    c: &mut LearnerCounters,
    ratio: &mut Ratio,
    msg: &EpisodeMsg,
) -> anyhow::Result<()> {
    accounted.add(EpisodeId {
        actor: msg.actor,
        generation: msg.generation as u8,
        episode: msg.episode,
    });
    c.per_actor_episodes[msg.actor as usize] += 1;
    let lag = trainer.counters().weight_version - msg.weight_version;
    c.policy_lag_sum += lag;
    c.max_policy_lag = c.max_policy_lag.max(lag);
    let steps = ratio.steps(msg.length);
    let mut sampler = Sampler {
        bus: &ports.bus,
        client: &ports.client,
        listener: &ports.listener,
        wake_replay: &ports.wake_replay,
        batch: trainer.replay_batch_size(),
        timeout: ports.timeout,
        after: *accounted,
        remaining: steps,
        pending: None,
    };
    let replay_len =
        (trainer.counters().env_steps as usize + msg.length as usize).min(cfg.replay.capacity);
    let sampled = &mut c.sampled;
    trainer.episode_end(
        msg.actor,
        &EpisodeSummary::from(msg),
        replay_len,
        steps,
        |batch| {
            sampler.next(batch)?;
            *sampled += batch.len() as u64;
            Ok(())
        },
    )?;
    c.owed_steps = ratio.owed;
    trainer.scalar("runtime/policy_lag", lag as f64)
}

/// The learner's ends of the run's services.
struct Ports {
    bus: Bus,
    episodes: ipc::Subscriber<EpisodeMsg>,
    client: ipc::SampleClient,
    snapshots: ipc::SnapshotClient,
    control: ipc::Publisher<ControlMsg>,
    weights: ipc::Publisher<[f32], WeightsHeader>,
    listener: ipc::Listener,
    wake_actors: ipc::Notifier,
    wake_replay: ipc::Notifier,
    timeout: Duration,
}

impl Ports {
    /// Opens them for the run of `cfg` in `launch`, the weights for up to `max_len` f32.
    fn open(cfg: &Config, launch: &str, max_len: usize) -> anyhow::Result<Self> {
        ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config))?;
        let bus = Bus::open(&cfg.runtime.run_id, launch, "learner")?;
        Ok(Self {
            episodes: bus.episodes_subscriber()?,
            client: bus.sample_client()?,
            snapshots: bus.snapshot_client()?,
            control: bus.control_publisher()?,
            weights: bus.weights_publisher(max_len)?,
            listener: bus.listener(Role::Learner)?,
            wake_actors: bus.notifier(Role::Actors)?,
            wake_replay: bus.notifier(Role::Replay)?,
            timeout: Duration::from_secs_f64(cfg.runtime.peer_timeout),
            bus,
        })
    }

    /// The trainer's current policies to the actors, with its progress and `accounted`.
    fn publish(
        &self,
        trainer: &Trainer,
        accounted: &Cut,
        header: &mut WeightsHeader,
    ) -> anyhow::Result<()> {
        let t = trainer.counters();
        header.version = t.weight_version;
        header.learner_steps = t.learner_steps;
        header.env_steps = t.env_steps;
        header.episodes = t.episodes;
        header.accounted = *accounted;
        let payload = weights_message(&trainer.policies(), header);
        let sample = self
            .weights
            .loan_slice_uninit(payload.len())
            .map_err(|e| anyhow::anyhow!("loan weights: {e:?}"))?;
        let mut sample = sample.write_from_slice(&payload);
        *sample.user_header_mut() = *header;
        sample
            .send()
            .map_err(|e| anyhow::anyhow!("send weights: {e:?}"))?;
        let _ = self.wake_actors.notify();
        Ok(())
    }

    /// A full checkpoint: replay saves the transitions of the accounted episodes, then the
    /// learner its state beside them.
    fn save_full(
        &self,
        trainer: &mut Trainer,
        accounted: &Cut,
        c: &mut LearnerCounters,
        start: Instant,
    ) -> anyhow::Result<()> {
        self.try_save_full(trainer, accounted, c, start)
            .inspect_err(|_| trainer.discard_unfinished_checkpoint())
    }

    fn try_save_full(
        &self,
        trainer: &mut Trainer,
        accounted: &Cut,
        c: &mut LearnerCounters,
        start: Instant,
    ) -> anyhow::Result<()> {
        let episodes = trainer.counters().episodes;
        let pending = self
            .snapshots
            .send_copy(SnapshotRequest {
                checkpoint: episodes,
                cut: *accounted,
            })
            .map_err(|e| anyhow::anyhow!("send snapshot request: {e:?}"))?;
        let _ = self.wake_replay.notify();
        let done = await_replay(
            &self.bus,
            &self.listener,
            self.timeout,
            &format!("replay did not save its buffer for checkpoint {episodes}"),
            || {
                Ok(pending
                    .receive()
                    .map_err(|e| anyhow::anyhow!("receive snapshot response: {e:?}"))?
                    .map(|r| *r.payload()))
            },
        )?;
        anyhow::ensure!(
            done.saved,
            "learner: replay could not save its buffer for checkpoint {episodes} (see logs/replay.log)"
        );
        c.checkpoints += 1;
        c.wall_seconds = start.elapsed().as_secs_f64();
        trainer.save_checkpoint(accounted, serde_json::to_value(&*c)?)?;
        Ok(())
    }

    /// Tells every process the run is over.
    fn shutdown(&self) {
        let _ = ipc::publish_copy(
            &self.control,
            ControlMsg::Shutdown,
            0,
            Duration::ZERO,
            &|| false,
        );
        let _ = self.wake_actors.notify();
        let _ = self.wake_replay.notify();
    }
}

/// What the learner knows of each actor from its arriving episode ends: when it was last
/// heard from, and its newest process generation.
struct Arrivals {
    silence: Silence,
    generations: Vec<u32>,
}

impl Arrivals {
    /// Generations start from those of `accounted` (a resumed run's checkpoint).
    fn new(actors: usize, accounted: &Cut, timeout: Duration) -> Self {
        Self {
            silence: Silence::new(actors, timeout),
            generations: accounted.generations[..actors].to_vec(),
        }
    }

    /// Notes an arriving episode end; returns the restarts it reveals (an actor killed
    /// three times before its next episode end shows as generation + 3).
    fn heard(&mut self, msg: &EpisodeMsg) -> anyhow::Result<u64> {
        let a = msg.actor as usize;
        anyhow::ensure!(a < self.generations.len(), "episode from unknown actor {a}");
        self.silence.heard(a);
        let before = self.generations[a];
        if msg.generation <= before {
            return Ok(0);
        }
        self.generations[a] = msg.generation;
        tracing::warn!(
            "actor {a} restarted (generation {} after {before}): the episode its dead process had not finished was dropped with it",
            msg.generation
        );
        Ok(u64::from(msg.generation - before))
    }
}

/// Gradient steps per episode end: `algo.gradient_steps`, or in async mode with
/// `runtime.samples_per_insert` (times each transition is sampled, Reverb's ratio)
/// `length * samples_per_insert / batch_size`, the fraction carried to the next.
struct Ratio {
    per_episode: u32,
    per_transition: f64,
    owed: f64,
}

impl Ratio {
    fn of(cfg: &Config, owed: f64) -> Self {
        let spi = match cfg.runtime.mode {
            Mode::Async => cfg.runtime.samples_per_insert,
            Mode::Sync => 0.0,
        };
        Self {
            per_episode: cfg.algo.gradient_steps,
            per_transition: spi / cfg.algo.batch_size as f64,
            owed,
        }
    }

    fn steps(&mut self, length: u32) -> u32 {
        if self.per_transition == 0.0 {
            return self.per_episode;
        }
        self.owed += f64::from(length) * self.per_transition;
        let whole = self.owed.floor();
        self.owed -= whole;
        whole as u32
    }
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
        if let Some(silent) = self.newly_silent() {
            tracing::warn!(
                "learner: waiting for episodes: silent {silent}; the run is saved and stopped after {:.0} s without any",
                self.timeout.as_secs_f64()
            );
        }
        None
    }

    /// While other actors send episodes: names an actor silent for [`SILENCE_WARNING`]
    /// (stopped or stalled; the run goes on with the others).
    fn warn_stragglers(&mut self) {
        if let Some(silent) = self.newly_silent() {
            tracing::warn!(
                "learner: silent {silent} while the other actors send episodes (stopped or stalled?); training goes on with theirs"
            );
        }
    }

    /// The actors silent for longer than [`SILENCE_WARNING`], at most once per that time.
    fn newly_silent(&mut self) -> Option<String> {
        if self.warned.elapsed() < SILENCE_WARNING {
            return None;
        }
        let silent = self.silent(SILENCE_WARNING);
        if silent.is_empty() {
            return None;
        }
        self.warned = Instant::now();
        Some(silent.join(", "))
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
