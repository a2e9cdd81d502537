//! Expert demonstrations beside replay (`replay.demo_episodes`, `replay.demo_share`, R):
//! episodes of the scripted expert, generated from their own seeds when a run starts (and
//! again, identically, when it resumes), from which a fixed share of every batch is drawn,
//! as RLPD's symmetric sampling and DDPGfD do. The learner side only: replay and actors
//! never see them.

use actor::acting::{run_episode, Agent};
use actor::env;
use common::transition::EpisodeId;
use common::{seeds, Config, Rng, Transition};

/// Actor index of demonstration transitions (no actor of a run has it).
pub const DEMO_ACTOR: u32 = u32::MAX - 1;

pub struct Demos {
    transitions: Vec<Transition>,
    rng: Rng,
    /// Demonstration transitions per batch.
    take: usize,
}

impl Demos {
    /// The demonstrations of `cfg`, or `None` if it has none.
    pub fn new(cfg: &Config) -> anyhow::Result<Option<Demos>> {
        let r = &cfg.replay;
        if r.demo_episodes == 0 {
            return Ok(None);
        }
        let mut env = env::make(cfg.run.task, &cfg.env);
        let spec = env.spec().clone();
        let mut expert = Agent::demonstrator(cfg, &spec);
        let (mut transitions, mut episode) = (Vec::new(), Vec::new());
        for e in 0..r.demo_episodes {
            let id = EpisodeId {
                actor: DEMO_ACTOR,
                generation: 0,
                episode: e,
            };
            let seed = seeds::demo_seed(cfg.run.seed, e as u64);
            run_episode(env.as_mut(), &mut expert, seed, 0.0, false, id, |t, _| {
                episode.push(*t)
            });
            actor::episode_data::prepare(cfg, &mut episode, seed);
            transitions.append(&mut episode);
        }
        let take = (r.demo_share * cfg.algo.batch_size as f64).round() as usize;
        Ok(Some(Demos {
            transitions,
            rng: seeds::demo_stream(cfg.run.seed),
            take,
        }))
    }

    /// Demonstration transitions in each batch.
    pub fn take(&self) -> usize {
        self.take
    }

    pub fn len(&self) -> usize {
        self.transitions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.transitions.is_empty()
    }

    /// Appends [`Self::take`] uniformly drawn demonstration transitions to `batch`.
    pub fn sample_into(&mut self, batch: &mut Vec<Transition>) {
        let n = self.transitions.len() as u64;
        for _ in 0..self.take {
            batch.push(self.transitions[(self.rng.next_u64() % n) as usize]);
        }
    }

    /// The sampling stream, for checkpoints.
    pub fn rng(&self) -> &Rng {
        &self.rng
    }

    pub fn set_rng(&mut self, rng: Rng) {
        self.rng = rng;
    }
}
