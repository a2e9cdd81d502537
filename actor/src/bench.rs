//! `actor bench-env`: env steps per second on one core with random actions.

use crate::env;
use common::{Config, Rng};
use std::time::Instant;

/// The figures `actor bench-env --json` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EnvBench {
    pub task: &'static str,
    pub steps: u64,
    pub episodes: u64,
    pub seconds: f64,
    pub steps_per_s: f64,
    /// Physics substeps per second (steps_per_s x substeps).
    pub physics_steps_per_s: f64,
    /// Simulated time per env step, s, and its physics substeps.
    pub sim_time_per_step: f64,
    pub substeps: u32,
    pub physics_dt: f64,
    pub solver_iterations: u32,
    /// Share of the time spent in resets (scene rebuilds).
    pub reset_share: f64,
}

/// Steps `cfg.run.task` for `steps` env steps with uniform random actions, resetting at
/// episode ends, and times it.
pub fn bench_env(cfg: &Config, steps: u64) -> EnvBench {
    let mut env = env::make(cfg.run.task, &cfg.env);
    let dim = env.spec().action_dim;
    let mut rng = Rng::derive(cfg.run.seed, 0xbe7c);
    let mut action = vec![0.0f32; dim];
    let mut episodes = 1u64;
    let mut reset_time = 0.0;
    let start = Instant::now();
    env.reset(rng.next_u64());
    for _ in 0..steps {
        for a in action.iter_mut() {
            *a = rng.range(-1.0, 1.0) as f32;
        }
        if env.step(&action).outcome.is_done() {
            let t = Instant::now();
            env.reset(rng.next_u64());
            reset_time += t.elapsed().as_secs_f64();
            episodes += 1;
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let ur3 = cfg.run.task != common::Task::Pendulum;
    let substeps = if ur3 { cfg.env.substeps } else { 1 };
    let sim_time = if ur3 {
        cfg.env.control_dt as f64
    } else {
        env::pendulum::DT
    };
    EnvBench {
        task: cfg.run.task.name(),
        steps,
        episodes,
        seconds,
        steps_per_s: steps as f64 / seconds,
        physics_steps_per_s: (steps * substeps as u64) as f64 / seconds,
        sim_time_per_step: sim_time,
        substeps,
        physics_dt: sim_time / substeps as f64,
        solver_iterations: cfg.env.solver_iterations,
        reset_share: reset_time / seconds,
    }
}
