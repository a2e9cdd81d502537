//! `learner bench-update`: gradient steps per second at batch 256 on one thread, with the
//! shapes of Pick-and-Lift (state 55, z 5, action 7) and random batches.

use common::{Config, Rng};
use learning::batch::{random_transitions, Batch, Dims};
use learning::methods;
use std::time::Instant;

/// What `learner bench-update --json` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct UpdateBench {
    #[serde(rename = "impl")]
    pub implementation: &'static str,
    pub method: &'static str,
    pub threads: i32,
    pub batch: usize,
    pub obs: usize,
    pub act: usize,
    pub us_per_step: f64,
    pub steps_per_s: f64,
    /// The CPU and the kernels the products ran on.
    pub kernels: learning::kernels::KernelPath,
}

pub fn bench_update(cfg: &Config, steps: u32, warmup: u32) -> UpdateBench {
    tch::set_num_threads(1);
    let dims = Dims {
        state: 55,
        z: 5,
        action: 7,
        skill: cfg.skill_dim(),
    };
    let mut learner = methods::build(cfg, dims, 0);
    let mut rng = Rng::new(1);
    let batch = random_transitions(cfg.algo.batch_size, &mut rng);
    let b = Batch::new(&batch, &dims, cfg.algo.gamma);
    for _ in 0..warmup {
        learner.update(&b);
    }
    let start = Instant::now();
    for _ in 0..steps {
        learner.update(&b);
    }
    let s = start.elapsed().as_secs_f64();
    UpdateBench {
        implementation: "tch",
        method: cfg.algo.method.name(),
        threads: tch::get_num_threads(),
        batch: cfg.algo.batch_size,
        obs: dims.state,
        act: dims.action,
        us_per_step: s / steps as f64 * 1e6,
        steps_per_s: steps as f64 / s,
        kernels: learning::kernels::KernelPath::detect(),
    }
}
