//! DIAYN with continuous skills (appendix B.1.3), on SAC: a skill k ~ N(0, I_L) fixed per
//! episode is part of the policy's and critics' input, and a discriminator q(k | s) is
//! learned by maximum likelihood. The critics see the reward plus the pseudo-reward
//!   r_D = clip(log q(k | s') - log p(k), -2L, 2L),
//! recomputed with the current discriminator at every update (never stored), scaled by
//! lambda_D. DIAYN+z also feeds z to policy and critics.

use super::{agent_state, export, load_agent, restore, temperature, Learner, PolicyWeights, Stats};
use crate::agent::SacAgent;
use crate::batch::{input, Batch, Dims};
use crate::nets::{standard_normal_log_prob, Discriminator};
use crate::optim::Adam;
use common::config::{Config, TemperatureSetting};
use common::Rng;
use std::collections::BTreeMap;
use tch::Tensor;

/// The skill discriminator and its pseudo-reward, shared by DIAYN and EBE-AC with DIAYN.
pub struct Skills {
    pub discriminator: Discriminator,
    opt: Adam,
    /// lambda_D.
    scale: f64,
    /// The clip of r_D: 2L.
    clip: f64,
}

impl Skills {
    pub fn new(cfg: &Config, d: Dims, rng: &mut Rng) -> Self {
        let c = &cfg.diayn;
        let discriminator = Discriminator::new(
            d.state,
            &cfg.network.discriminator_hidden,
            c.skill_dim,
            (c.log_std_min, c.log_std_max),
            rng,
        );
        Self {
            opt: Adam::new(&discriminator.net.params, cfg.algo.lr),
            discriminator,
            scale: c.reward_scale,
            clip: 2.0 * c.skill_dim as f64,
        }
    }

    /// r_D = clip(log q(k | s') - log p(k), -2L, 2L), without gradients.
    pub fn pseudo_reward(&self, b: &Batch) -> Tensor {
        let _guard = tch::no_grad_guard();
        (self.discriminator.log_prob(&b.s2, &b.k) - standard_normal_log_prob(&b.k))
            .clamp(-self.clip, self.clip)
    }

    /// The reward the critics see: r + lambda_D r_D.
    pub fn reward(&self, b: &Batch, r_d: &Tensor) -> Tensor {
        &b.reward + r_d * self.scale
    }

    /// One maximum-likelihood step of q(k | s') on the batch's (s', k); returns the loss.
    pub fn update(&mut self, b: &Batch) -> f64 {
        let loss = -self
            .discriminator
            .log_prob(&b.s2, &b.k)
            .mean(tch::Kind::Float);
        let grad = Tensor::run_backward(&[&loss], &[&self.discriminator.net.params], false, false);
        self.opt.step(&mut self.discriminator.net.params, &grad[0]);
        loss.double_value(&[])
    }

    pub fn state(&self, out: &mut Vec<(String, Tensor)>) {
        out.push((
            "disc.params".into(),
            self.discriminator.net.params.detach().copy(),
        ));
        out.push(("disc.adam_m".into(), self.opt.m.copy()));
        out.push(("disc.adam_v".into(), self.opt.v.copy()));
        out.push((
            "disc.counters".into(),
            Tensor::from_slice(&[self.opt.t as f64]),
        ));
    }

    pub fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()> {
        restore(state, "disc.params", &self.discriminator.net.params)?;
        restore(state, "disc.adam_m", &self.opt.m)?;
        restore(state, "disc.adam_v", &self.opt.v)?;
        let t = state
            .get("disc.counters")
            .ok_or_else(|| anyhow::anyhow!("checkpoint has no tensor `disc.counters`"))?;
        self.opt.t = t.double_value(&[0]) as i64;
        Ok(())
    }
}

pub struct Diayn {
    agent: SacAgent,
    skills: Skills,
    with_z: bool,
}

impl Diayn {
    pub fn new(cfg: &Config, d: Dims, rng: &mut Rng) -> Self {
        let with_z = cfg.algo.method.plain_policy_sees_z();
        let x = d.state + d.skill + if with_z { d.z } else { 0 };
        let w = temperature(cfg, TemperatureSetting::Auto, d.action);
        Self {
            agent: SacAgent::new(x, d.action, &cfg.network, &cfg.algo, w, rng),
            skills: Skills::new(cfg, d, rng),
            with_z,
        }
    }
}

impl Learner for Diayn {
    fn update(&mut self, b: &Batch) -> Stats {
        let (x, x2) = if self.with_z {
            (input(&[&b.s, &b.z, &b.k]), input(&[&b.s2, &b.z2, &b.k]))
        } else {
            (input(&[&b.s, &b.k]), input(&[&b.s2, &b.k]))
        };
        let r_d = self.skills.pseudo_reward(b);
        let reward = self.skills.reward(b, &r_d);
        let s = self.agent.step(&x, &b.a, &reward, &b.not_done, &x2);
        let disc_loss = self.skills.update(b);
        let mut stats = s.named();
        stats.extend([
            ("disc_loss", disc_loss),
            ("diayn_reward", r_d.mean(tch::Kind::Float).double_value(&[])),
        ]);
        stats
    }

    fn policies(&self) -> Vec<PolicyWeights> {
        vec![export(&self.agent)]
    }

    fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        agent_state("pi", &self.agent, &mut out);
        self.skills.state(&mut out);
        out
    }

    fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()> {
        load_agent("pi", &mut self.agent, state)?;
        self.skills.load(state)
    }
}
