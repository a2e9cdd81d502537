//! Single-process training (`learner train-local`): env, replay and learner in one
//! process, no IPC, calling the same pieces the distributed runtime calls: the actor's
//! [`Agent`] acting through the pure-Rust policy on exported weights, the FIFO
//! [`ReplayBuffer`], and the [`Trainer`] for the gradient steps after each episode end.
//! Runtime code only: no loss math here.

use crate::trainer::{TrainReport, Trainer};
use actor::acting::{run_episode, Agent};
use actor::env;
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
    let (mut trainer, mut replay, mut replay_rng) = if resume {
        let checkpoint = Trainer::read_checkpoint(cfg, run_dir)?;
        let snapshot = replay::snapshot::read(&checkpoint.dir.join("replay.bin"))
            .map_err(|e| BadInput(format!("{e:#}")))?;
        let (buffer, rng, _) = snapshot.into_buffer(cfg.replay.capacity);
        (Trainer::resume(cfg, run_dir, checkpoint)?, buffer, rng)
    } else {
        (
            Trainer::new(cfg, run_dir)?,
            ReplayBuffer::<Transition>::new(cfg.replay.capacity),
            seeds::replay_stream(master),
        )
    };
    let mut env = env::make(cfg.run.task, &cfg.env);
    let spec = env.spec().clone();
    let mut agent = Agent::new(cfg, &spec);
    agent.set_weights(trainer.counters().weight_version, trainer.policies())?;
    // One actor: the episodes trained on are its first `episodes`.
    let save_full = |trainer: &mut Trainer,
                     replay: &ReplayBuffer<Transition>,
                     rng: &common::Rng|
     -> anyhow::Result<()> {
        let mut cut = Cut::default();
        cut.episodes[0] = trainer.counters().episodes as u32;
        let dir = trainer.checkpoint_dir();
        std::fs::create_dir_all(&dir)?;
        replay::snapshot::write(&dir.join("replay.bin"), replay, rng, &cut)?;
        trainer.save_checkpoint(&cut, serde_json::Value::Null)?;
        Ok(())
    };
    let interrupt = common::cli::termination_flag()?;
    let interrupted = || interrupt.load(std::sync::atomic::Ordering::Relaxed);
    let mut episode_buf = Vec::new();
    while !trainer.done() && !interrupted() {
        let episode = trainer.counters().episodes;
        let seed = seeds::episode_seed(master, 0, episode);
        let ep = run_episode(
            env.as_mut(),
            &mut agent,
            seed,
            trainer.fraction(),
            false,
            EpisodeId {
                actor: 0,
                generation: 0,
                episode: episode as u32,
            },
            |t, _| episode_buf.push(*t),
        );
        actor::episode_data::prepare(cfg, &mut episode_buf, seed);
        for t in episode_buf.drain(..) {
            replay.push(t);
        }
        let batch_size = trainer.replay_batch_size();
        let steps = cfg.algo.gradient_steps;
        let updated = trainer.episode_end(0, &ep, replay.len(), steps, |batch| {
            replay.sample_into(&mut replay_rng, batch_size, batch);
            Ok(())
        })?;
        if updated {
            agent.set_weights(trainer.counters().weight_version, trainer.policies())?;
        }
        if trainer.checkpoint_due() {
            save_full(&mut trainer, &replay, &replay_rng)?;
        }
    }
    // The end of the run, or Ctrl-C: save it as it stands.
    if trainer.checkpoint_pending() {
        save_full(&mut trainer, &replay, &replay_rng)?;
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
