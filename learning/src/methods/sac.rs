//! SAC (and SAC+z, appendix D.4): one SAC v2 agent on s, or on (s, z).
//!
//! One gradient step, as in CleanRL's `sac_continuous_action.py`:
//!   a' ~ pi(.|x'),  y = r + gamma (1 - d) (min_j Qbar_j(x', a') - w log pi(a'|x'))
//!   critics:  min sum_j (Q_j(x, a) - y)^2
//!   policy:   min w log pi(a~|x) - min_j Q_j(x, a~),  a~ ~ pi(.|x) reparameterized
//!   temperature: min -log w (log pi(a~|x) - |A|);  targets: Polyak with tau.

use super::{agent_state, export, load_agent, temperature, Learner, PolicyWeights, Stats};
use crate::agent::SacAgent;
use crate::batch::{input, Batch, Dims};
use common::config::{Config, TemperatureSetting};
use common::Rng;
use std::collections::BTreeMap;
use tch::Tensor;

pub struct Sac {
    agent: SacAgent,
    /// SAC+z: the heuristic z is part of the input.
    with_z: bool,
}

impl Sac {
    pub fn new(cfg: &Config, d: Dims, rng: &mut Rng) -> Self {
        let with_z = cfg.algo.method.spec().policies[0].z;
        let x = d.state + if with_z { d.z } else { 0 };
        let w = temperature(cfg, TemperatureSetting::Auto, d.action);
        Self {
            agent: SacAgent::new(x, d.action, &cfg.network, &cfg.algo, w, rng),
            with_z,
        }
    }

    fn inputs(&self, b: &Batch) -> (Tensor, Tensor) {
        if self.with_z {
            (input(&[&b.s, &b.z]), input(&[&b.s2, &b.z2]))
        } else {
            (b.s.shallow_clone(), b.s2.shallow_clone())
        }
    }
}

impl Learner for Sac {
    fn update(&mut self, b: &Batch) -> Stats {
        let (x, x2) = self.inputs(b);
        self.agent
            .step(&x, &b.a, &b.reward, &b.not_done, &x2)
            .named()
    }

    fn policies(&self) -> Vec<PolicyWeights> {
        vec![export(&self.agent)]
    }

    fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        agent_state("pi", &self.agent, &mut out);
        out
    }

    fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()> {
        load_agent("pi", &mut self.agent, state)
    }
}
