//! Single-process training (`learner train-local`): env, replay and learner in one
//! process, no IPC, calling the same pieces the distributed runtime calls: the actor's
//! [`Agent`] acting through the pure-Rust policy on exported weights, the FIFO
//! [`ReplayBuffer`], and the [`Trainer`] for the gradient steps after each episode end.
//! With `train.overlap_acting` the next episode is acted on a second thread while the
//! learner trains. Runtime code only: no loss math here.

use crate::pending::Pending;
use crate::trainer::{TrainReport, Trainer};
use actor::acting::{run_episode, Agent, EpisodeSummary};
use actor::env::{self, Env};
use anyhow::Context;
use common::cli::{BadInput, Interrupted};
use common::cut::Cut;
use common::transition::EpisodeId;
use common::{seeds, Config, Transition};
use replay::ReplayBuffer;
use std::path::Path;

/// Trains `cfg` in this process, writing metrics and full checkpoints to `run_dir`; with
/// `resume`, goes on from the run's latest checkpoint.
pub fn train_local(cfg: &Config, run_dir: &Path, resume: bool) -> anyhow::Result<TrainReport> {
    let master = cfg.run.seed;
    let (mut trainer, mut replay, mut replay_rng, mut pending) = if resume {
        // A run another process still writes is refused before its checkpoint is judged.
        common::run_lock::lock(run_dir)?;
        crate::compact::expand(cfg, run_dir)?;
        let checkpoint = Trainer::read_checkpoint(cfg, run_dir)?;
        let bad = |e: anyhow::Error| BadInput(format!("{e:#}"));
        let snapshot = replay::snapshot::read(&checkpoint.dir.join("replay.bin")).map_err(bad)?;
        let pending = Pending::read(&checkpoint.state.runtime)
            .with_context(|| {
                format!(
                    "{}: runtime: not a train-local checkpoint (a run of `learner run` goes on with `deploy/local.sh --resume {}`)",
                    checkpoint.dir.join("resume.json").display(),
                    run_dir.display()
                )
            })
            .map_err(bad)?;
        let trained = checkpoint.state.cut.episodes[0] as u64;
        let (buffer, rng, held) = snapshot.into_buffer(cfg.replay.capacity);
        if held.episodes[0] as u64 != trained + pending.episode.is_some() as u64 {
            return Err(BadInput(format!(
                "{}: replay holds {} episodes for {trained} trained on and {} pending: not one checkpoint",
                checkpoint.dir.display(),
                held.episodes[0],
                pending.episode.is_some() as u8
            ))
            .into());
        }
        let trainer = Trainer::resume(cfg, run_dir, checkpoint)?;
        (trainer, buffer, rng, pending.episode)
    } else {
        (
            Trainer::new(cfg, run_dir)?,
            ReplayBuffer::<Transition>::new(cfg.replay.capacity),
            seeds::replay_stream(master),
            None,
        )
    };
    let mut env = env::make(cfg.run.task, &cfg.env);
    let spec = env.spec().clone();
    let mut agent = Agent::new(cfg, &spec);
    agent.set_weights(trainer.counters().weight_version, trainer.policies())?;
    // One actor: replay holds its first `episodes` trained on, and the pending one.
    let save_full = |trainer: &mut Trainer,
                     replay: &ReplayBuffer<Transition>,
                     rng: &common::Rng,
                     pending: &Option<EpisodeSummary>|
     -> anyhow::Result<()> {
        let mut trained = Cut::default();
        trained.episodes[0] = trainer.counters().episodes as u32;
        let mut held = trained;
        held.episodes[0] += pending.is_some() as u32;
        let dir = trainer.checkpoint_dir();
        let saved = (|| -> anyhow::Result<()> {
            std::fs::create_dir_all(&dir)?;
            replay::snapshot::write(&dir.join("replay.bin"), replay, rng, &held)?;
            trainer.save_checkpoint(&trained, Pending::value(pending)?)?;
            Ok(())
        })();
        saved.inspect_err(|_| trainer.discard_unfinished_checkpoint())
    };
    let interrupt = common::signals::termination_flag()?;
    let interrupted = || interrupt.load(std::sync::atomic::Ordering::Relaxed);
    let mut episode_buf = Vec::new();
    while !trainer.done() && !interrupted() {
        let episode = trainer.counters().episodes;
        let ep = match pending.take() {
            Some(ep) => ep,
            None => {
                let fraction = trainer.fraction();
                let ep = act(
                    cfg,
                    env.as_mut(),
                    &mut agent,
                    episode,
                    fraction,
                    &mut episode_buf,
                );
                for t in episode_buf.drain(..) {
                    replay.push(t);
                }
                ep
            }
        };
        let batch_size = trainer.replay_batch_size();
        let steps = cfg.algo.gradient_steps;
        let mut train = |trainer: &mut Trainer| {
            trainer.episode_end(0, &ep, replay.len(), steps, |batch| {
                replay.sample_into(&mut replay_rng, batch_size, batch);
                Ok(())
            })
        };
        let updated = if cfg.train.overlap_acting {
            // The next episode acts with the weights and schedule before this update.
            let fraction = trainer.fraction();
            let (updated, next) = std::thread::scope(|s| {
                let acting = s.spawn(|| {
                    act(
                        cfg,
                        env.as_mut(),
                        &mut agent,
                        episode + 1,
                        fraction,
                        &mut episode_buf,
                    )
                });
                let updated = train(&mut trainer);
                let next = acting
                    .join()
                    .unwrap_or_else(|e| std::panic::resume_unwind(e));
                (updated, next)
            });
            for t in episode_buf.drain(..) {
                replay.push(t);
            }
            pending = Some(next);
            updated?
        } else {
            train(&mut trainer)?
        };
        if updated {
            agent.set_weights(trainer.counters().weight_version, trainer.policies())?;
        }
        if trainer.checkpoint_due() {
            save_full(&mut trainer, &replay, &replay_rng, &pending)?;
        }
    }
    // The end of the run, or Ctrl-C: save it as it stands.
    if trainer.checkpoint_pending() {
        save_full(&mut trainer, &replay, &replay_rng, &pending)?;
    }
    let report = trainer.finish()?;
    if interrupted() {
        return Err(Interrupted(format!(
            "interrupted after {} episodes: the run is saved, go on with `learner train-local --resume {}`",
            report.episodes,
            run_dir.display()
        ))
        .into());
    }
    Ok(report)
}

/// Plays episode `episode` of the one actor, its transitions prepared for replay into
/// `buf`.
fn act(
    cfg: &Config,
    env: &mut dyn Env,
    agent: &mut Agent,
    episode: u64,
    fraction: f64,
    buf: &mut Vec<Transition>,
) -> EpisodeSummary {
    let seed = seeds::episode_seed(cfg.run.seed, 0, episode);
    let id = EpisodeId {
        actor: 0,
        generation: 0,
        episode: episode as u32,
    };
    let ep = run_episode(env, agent, seed, fraction, false, id, |t, _| buf.push(*t));
    actor::episode_data::prepare(cfg, buf, seed);
    ep
}
