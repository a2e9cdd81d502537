//! What a finished episode becomes in replay: its plain transitions, hindsight-relabelled
//! copies (`replay.her_copies`, R) and n-step windows (`algo.n_step`, R). The same in
//! `learner train-local`, the actor process and the learner's demonstrations.

use crate::env::ur3;
use common::transition::n_step;
use common::{seeds, Config, Transition};
use rapier3d::prelude::Vector;

/// Turns one finished episode's plain transitions (in place) into what replay stores: with
/// `replay.her_copies` = k, k copies of every step whose target is where the cube was after
/// a uniformly drawn step at or after it (HER's "future" strategy), appended after the
/// steps; then the steps become n-step windows (the copies stay one-step). The last
/// transition stays marked `last`. `episode_seed` seeds the draws.
pub fn prepare(cfg: &Config, episode: &mut Vec<Transition>, episode_seed: u64) {
    let steps = episode.len();
    let copies = cfg.replay.her_copies as usize;
    if steps == 0 || (copies == 0 && cfg.algo.n_step <= 1) {
        return;
    }
    let mut relabelled = Vec::with_capacity(steps * copies);
    if let (true, Some(task)) = (copies > 0, ur3::Ur3Task::of(cfg.run.task)) {
        let mut rng = seeds::her_stream(episode_seed);
        let cube = |t: &Transition| {
            let s = &t.next_state[ur3::state::CUBE..];
            Vector::new(s[0], s[1], s[2])
        };
        for i in 0..steps {
            for _ in 0..copies {
                let j = i + (rng.next_u64() % (steps - i) as u64) as usize;
                let goal = cube(&episode[j]);
                relabelled.push(ur3::relabel(task, &cfg.env, &episode[i], goal));
            }
        }
    }
    n_step(episode, cfg.algo.n_step, cfg.algo.gamma);
    if let Some(last) = relabelled.last_mut() {
        episode[steps - 1].last = false;
        last.last = true;
    }
    episode.append(&mut relabelled);
}
