//! Success must be the reward's optimum in the learnable profile, as the critic sees it.
//!
//! On seeded Pick-and-Lift episodes, two policies: the scripted expert (it succeeds), and
//! grasp-then-hold (the expert until both pads have touched the cube for 6 steps, then the
//! arm stands still with the gripper closed: the cube stays held until the time limit).
//! Their discounted returns are computed the way the critic's targets see them: with the
//! profile's reward (offset, penalty), its gamma, and its time handling (a time-out that
//! bootstraps continues with the last step's reward forever; with the time feature it is
//! terminal). The profile must rank success first on >= 95 % of the episodes; the paper's
//! reward, for contrast, ranks holding first on most of them.

use actor::env::ur3::{Ur3Env, Ur3Task};
use actor::env::{Env, Outcome};
use actor::expert::Expert;
use common::config::ActionSpace;
use common::{seeds, Config};
use std::path::Path;

const EPISODES: u64 = 60;
/// Steps both pads must touch the cube before the arm stands still.
const HELD_STEPS: u32 = 6;

/// The discounted return from the reset, as the critic's targets see it, and the outcome.
fn critic_return(cfg: &Config, seed: u64, hold: bool) -> (f64, Outcome) {
    let mut env = Ur3Env::new(Ur3Task::PickAndLift, cfg.env.clone());
    let timeout_terminal = env.spec().timeout_terminal;
    let dim = env.spec().action_dim;
    let mut expert = Expert::new(Ur3Task::PickAndLift, cfg.env.action_space);
    let mut obs = env.reset(seed);
    let gamma = cfg.algo.gamma;
    let (mut g, mut discount, mut held) = (0.0, 1.0, 0u32);
    loop {
        let action = if hold && held >= HELD_STEPS {
            match cfg.env.action_space {
                ActionSpace::Cartesian => vec![0.0, 0.0, 0.0, 0.0, 1.0],
                ActionSpace::JointVelocity => vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            }
        } else {
            expert.act(&obs)[..dim].to_vec()
        };
        let step = env.step(&action);
        g += discount * step.reward as f64;
        discount *= gamma;
        held = if step.obs.z[2] > 0.5 { held + 1 } else { 0 };
        obs = step.obs;
        match step.outcome {
            Outcome::Running => {}
            Outcome::TimeOut if !timeout_terminal => {
                // Bootstrapped: the critic values the last state as holding on forever.
                return (
                    g + discount * step.reward as f64 / (1.0 - gamma),
                    step.outcome,
                );
            }
            o => return (g, o),
        }
    }
}

/// The share of episodes on which succeeding is worth more than holding, over the
/// episodes where the expert succeeds and the held cube stays held.
fn success_beats_holding(cfg: &Config) -> f64 {
    let mut wins = 0;
    let mut counted = 0;
    for e in 0..EPISODES {
        let seed = seeds::episode_seed(cfg.run.seed, 0, e);
        let (success, o) = critic_return(cfg, seed, false);
        let (holding, h) = critic_return(cfg, seed, true);
        if o != Outcome::Success || h != Outcome::TimeOut {
            continue;
        }
        counted += 1;
        wins += (success > holding) as u32;
    }
    assert!(
        counted as u64 >= EPISODES * 9 / 10,
        "only {counted} comparable episodes"
    );
    wins as f64 / counted as f64
}

fn config(file: &str) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs")
        .join(file);
    Config::load(Some(&path), &[]).unwrap()
}

#[test]
fn success_is_the_optimum_of_the_learnable_profile() {
    let learnable = config("learnable/pick-and-lift/sac.toml");
    let share = success_beats_holding(&learnable);
    eprintln!("learnable profile: success beats holding on {share:.3} of the episodes");
    assert!(
        share >= 0.95,
        "success beats holding on {share:.2} of the episodes"
    );
    // The paper's reward (and joint actions, bootstrapped time-outs): holding pays more.
    let paper = config("pick-and-lift/sac.toml");
    let share = success_beats_holding(&paper);
    eprintln!("paper: success beats holding on {share:.3} of the episodes");
    assert!(share < 0.5, "paper: success beats holding on {share:.2}");
}
