//! DIAYN with continuous skills (appendix B.1.3), on SAC: a skill k ~ N(0, I_L) fixed per
//! episode is part of the policy's and critics' input, and a discriminator q(k | s) is
//! learned by maximum likelihood. The critics see the reward plus the pseudo-reward
//!   r_D = clip(log q(k | s') - log p(k), -2L, 2L),
//! recomputed with the current discriminator at every update (never stored), scaled by
//! lambda_D. DIAYN+z also feeds z to policy and critics. The discriminator's pass is
//! written by hand for the fast backend (`tests/gradients.rs` holds it to autograd).

use super::{agent_state, export, load_agent, restore, temperature, Learner, PolicyWeights, Stats};
use crate::agent::SacAgent;
use crate::batch::{input, Batch, Dims};
use crate::elementwise::exp;
use crate::manual::{self, data, data_mut, mlp_layers, tensor, Buf, Layer};
use crate::nets::{gaussian_log_density, standard_normal_log_prob, Discriminator};
use crate::optim::Adam;
use common::config::{Backend, Config, TemperatureSetting};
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
    /// For the fast backend's passes: the network's layers, L, the clamp of the log-std
    /// and the persistent gradient buffer.
    layers: Vec<Layer>,
    skill_dim: usize,
    log_std_range: (f32, f32),
    grad: Tensor,
    backend: Backend,
}

/// The fast pass of log q(k | s') on a batch: the network's layer outputs, and per entry
/// (k - mean) / std, 1 / std and the raw log-std; per row log q.
struct Discrimination {
    outs: Vec<Buf>,
    z: Vec<f32>,
    inv_std: Vec<f32>,
    raw_log_std: Vec<f32>,
    log_q: Vec<f32>,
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
            layers: mlp_layers(discriminator.net.sizes()),
            grad: discriminator.net.params.detach().zeros_like(),
            discriminator,
            scale: c.reward_scale,
            clip: 2.0 * c.skill_dim as f64,
            skill_dim: c.skill_dim,
            log_std_range: (c.log_std_min as f32, c.log_std_max as f32),
            backend: cfg.algo.backend,
        }
    }

    /// log q(k | s') = sum_i log N(k_i; mean_i(s'), std_i(s')) by the hand-written pass.
    fn discriminate(&self, b: &Batch) -> Discrimination {
        let rows = b.s2.size()[0] as usize;
        let l = self.skill_dim;
        let params = data(&self.discriminator.net.params);
        let outs = manual::forward(&self.layers, params, data(&b.s2), rows);
        let (out, k) = (outs.last().expect("output layer"), data(&b.k));
        let (lo, hi) = self.log_std_range;
        let mut d = Discrimination {
            z: Vec::with_capacity(rows * l),
            inv_std: Vec::with_capacity(rows * l),
            raw_log_std: Vec::with_capacity(rows * l),
            log_q: Vec::with_capacity(rows),
            outs: Vec::new(),
        };
        for (row, k) in out.chunks(2 * l).zip(k.chunks(l)) {
            let mut log_q = 0.0f32;
            for i in 0..l {
                let raw = row[l + i];
                let log_std = raw.clamp(lo, hi);
                let inv_std = exp(-log_std);
                let z = (k[i] - row[i]) * inv_std;
                log_q += gaussian_log_density(z, log_std);
                d.z.push(z);
                d.inv_std.push(inv_std);
                d.raw_log_std.push(raw);
            }
            d.log_q.push(log_q);
        }
        d.outs = outs;
        d
    }

    /// r_D = clip(log q(k | s') - log p(k), -2L, 2L), without gradients.
    pub fn pseudo_reward(&self, b: &Batch) -> Tensor {
        if self.backend == Backend::Reference {
            let _guard = tch::no_grad_guard();
            return (self.discriminator.log_prob(&b.s2, &b.k) - standard_normal_log_prob(&b.k))
                .clamp(-self.clip, self.clip);
        }
        let d = self.discriminate(b);
        let clip = self.clip as f32;
        let r: Vec<f32> = d
            .log_q
            .iter()
            .zip(data(&b.k).chunks(self.skill_dim))
            .map(|(log_q, k)| {
                let log_p: f32 = k.iter().map(|&k| gaussian_log_density(k, 0.0)).sum();
                (log_q - log_p).clamp(-clip, clip)
            })
            .collect();
        tensor(&r, r.len(), 1)
    }

    /// The reward the critics see: r + lambda_D r_D.
    pub fn reward(&self, b: &Batch, r_d: &Tensor) -> Tensor {
        &b.reward + r_d * self.scale
    }

    /// One maximum-likelihood step of q(k | s') on the batch's (s', k), minimizing
    /// `-mean_b log q(k | s')`; returns the loss.
    pub fn update(&mut self, b: &Batch) -> f64 {
        let (grad, loss) = self.gradient(b);
        self.opt.step(&mut self.discriminator.net.params, &grad);
        loss
    }

    /// The gradient of [`Self::update`]'s loss and the loss; by hand in the fast backend:
    /// per entry,
    /// d(-log q)/d mean = -z / std and d(-log q)/d log std = 1 - z^2 (0 where the log-std
    /// is clamped), over B.
    pub fn gradient(&mut self, b: &Batch) -> (Tensor, f64) {
        if self.backend == Backend::Reference {
            let params = &self.discriminator.net.params;
            let loss = -self
                .discriminator
                .log_prob(&b.s2, &b.k)
                .mean(tch::Kind::Float);
            let grad = crate::reference::gradient(&loss, params);
            return (grad, loss.double_value(&[]));
        }
        let d = self.discriminate(b);
        let rows = d.log_q.len();
        let l = self.skill_dim;
        let g = 1.0 / rows as f32;
        let (lo, hi) = self.log_std_range;
        let mut d_out = Buf::zeros(rows * 2 * l);
        for (r, row) in d_out.chunks_mut(2 * l).enumerate() {
            for i in 0..l {
                let k = r * l + i;
                let z = d.z[k];
                row[i] = -g * z * d.inv_std[k];
                let raw = d.raw_log_std[k];
                row[l + i] = if (lo..=hi).contains(&raw) {
                    g * (1.0 - z * z)
                } else {
                    0.0
                };
            }
        }
        let params = data(&self.discriminator.net.params);
        let grad = data_mut(&mut self.grad);
        let s2 = data(&b.s2);
        manual::backward(
            &self.layers,
            params,
            s2,
            &d.outs,
            d_out,
            rows,
            Some(grad),
            false,
        );
        let loss = -d.log_q.iter().map(|&v| v as f64).sum::<f64>() / rows as f64;
        (self.grad.shallow_clone(), loss)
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
        let with_z = cfg.algo.method.spec().policies[0].z;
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
