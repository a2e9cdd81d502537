//! One SAC v2 agent (Haarnoja et al. 2018): a tanh-Gaussian policy, twin critics with
//! Polyak targets and an entropy temperature. Every method is built from these pieces;
//! each piece reads like its equation, and the methods add their own reward terms.
//!
//! Two backends (`algo.backend`): the fast hand-written passes of [`crate::manual`]
//! (libtorch for the matmuls, loops for the rest), and the readable autograd losses of
//! [`crate::reference`] on the same parameters, drawing the same noise;
//! `tests/gradients.rs` holds the first to the second.

use crate::elementwise::{exp, log_one_minus_tanh_squared, standard_normals, tanh};
use crate::manual::{self, data, data_mut, mlp_layers, tensor, twin_layers, Buf, Layer};
use crate::nets::{gaussian_log_density, GaussianPolicy, TwinCritic};
use crate::optim::{Adam, Temperature};
use crate::reference;
use common::config::{AlgoConfig, Backend, NetworkConfig};
use common::policy::{LOG_STD_MAX, LOG_STD_MIN};
use common::Rng;
use tch::{Kind, Tensor};

/// Scalars of one agent's step, for the metrics.
#[derive(Clone, Copy, Debug, Default)]
pub struct SacStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub mean_q: f64,
    pub log_prob: f64,
    pub temperature: f64,
}

impl SacStats {
    /// The named metrics of one SAC agent, in the updates.csv order.
    pub fn named(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("critic_loss", self.critic_loss),
            ("actor_loss", self.actor_loss),
            ("temperature", self.temperature),
            ("mean_q", self.mean_q),
            ("log_prob", self.log_prob),
        ]
    }
}

/// A method's own term in the policy objective and in the soft value of its critic
/// (EBE-AC's information bonus), weighted by [`PolicyBonus::weight`], in the form of each
/// backend.
pub trait PolicyBonus {
    /// Its weight in the objective (EBE-AC's beta).
    fn weight(&self) -> f64;
    /// Per sample, with its derivatives (the fast passes).
    fn fast(&self, s: Sampled) -> Bonus;
    /// As a tensor [B, 1] of the pre-squash sample u [B, A] and log N(u) [B, 1], for
    /// autograd (the reference).
    fn reference(&self, u: &Tensor, log_n: &Tensor) -> Tensor;
}

/// A method's own term (unweighted), per sample, with its partial derivatives in the
/// pre-squash sample u ([B, A]) and in log N(u) ([B]).
pub struct Bonus {
    pub value: Vec<f32>,
    pub d_u: Vec<f32>,
    pub d_log_n: Vec<f32>,
}

/// What a method sees of a policy sample: the pre-squash u ([B, A], row-major) and
/// log N(u; mean, std) ([B]).
pub struct Sampled<'a> {
    pub u: &'a [f32],
    pub log_n: &'a [f32],
}

/// The policy network's layer outputs at some inputs (see [`SacAgent::policy_pass`]).
pub struct PolicyPass {
    outs: Vec<Buf>,
}

/// The policy's forward pass and its reparameterized sample, kept for the backward pass.
struct Draw {
    /// Each layer's output.
    outs: Vec<Buf>,
    /// Per [B, A] entry: noise, pre-squash sample, action, std, raw log-std.
    eps: Vec<f32>,
    u: Vec<f32>,
    a: Vec<f32>,
    std: Vec<f32>,
    raw_log_std: Vec<f32>,
    /// Per row: log N(u; mean, std) and log pi(a|x) = log N - sum log(1 - tanh(u)^2).
    log_n: Vec<f32>,
    log_prob: Vec<f32>,
}

pub struct SacAgent {
    pub policy: GaussianPolicy,
    pub critic: TwinCritic,
    pub target: TwinCritic,
    pub policy_opt: Adam,
    pub critic_opt: Adam,
    pub temperature: Temperature,
    /// The policy's sampling noise.
    pub noise: Rng,
    /// Where each layer's parameters sit in the flat tensors: the policy's, and critic
    /// 0's of the twin (and of its target); the persistent gradient buffers.
    actor_layers: Vec<Layer>,
    critic_layers: Vec<Layer>,
    actor_grad: Tensor,
    critic_grad: Tensor,
    action: usize,
    gamma: f64,
    tau: f64,
    backend: Backend,
}

/// One policy gradient: the gradient, the loss, mean log pi and the mean (unweighted)
/// bonus term.
pub struct PolicyGradient {
    pub grad: Tensor,
    pub loss: f64,
    pub log_prob: f64,
    pub bonus: f64,
}

impl SacAgent {
    /// An agent whose policy and critics take inputs of size `input` (the method decides
    /// what they are: s, (s, z), (s, k), ...).
    pub fn new(
        input: usize,
        action: usize,
        net: &NetworkConfig,
        algo: &AlgoConfig,
        temperature: Temperature,
        rng: &mut Rng,
    ) -> Self {
        let policy = GaussianPolicy::new(input, &net.actor_hidden, action, rng);
        let critic = TwinCritic::new(input + action, &net.critic_hidden, rng);
        let target = critic.clone_detached();
        Self {
            policy_opt: Adam::new(&policy.net.params, algo.lr),
            critic_opt: Adam::new(&critic.params, algo.lr),
            actor_layers: mlp_layers(policy.net.sizes()),
            critic_layers: twin_layers(critic.sizes(), 0),
            actor_grad: policy.net.params.detach().zeros_like(),
            critic_grad: critic.params.detach().zeros_like(),
            policy,
            critic,
            target,
            temperature,
            noise: Rng::new(rng.next_u64()),
            action,
            gamma: algo.gamma,
            tau: algo.tau,
            backend: algo.backend,
        }
    }

    /// a ~ pi(.|x) reparameterized: u = mean + std * eps, a = tanh(u), with
    /// log pi(a|x) = sum(-eps^2 / 2 - log std - ln(2 pi) / 2) - sum log(1 - tanh(u)^2).
    /// (`pass`: the policy's forward pass at `x` if already made.)
    fn draw(&mut self, x: &Tensor, pass: Option<PolicyPass>) -> Draw {
        let outs = pass.map_or_else(|| self.policy_forward(x), |p| p.outs);
        let out = outs.last().expect("output layer");
        let n = self.action;
        let rows = out.len() / (2 * n);
        let len = rows * n;
        // The noise first (one sequential stream), then every entry in one flat loop that
        // vectorizes, then the sums per row.
        let eps = standard_normals(&mut self.noise, len);
        let (mut mean, mut raw_log_std) = (Vec::with_capacity(len), Vec::with_capacity(len));
        for row in out.chunks(2 * n) {
            mean.extend_from_slice(&row[..n]);
            raw_log_std.extend_from_slice(&row[n..]);
        }
        let (mut u, mut a, mut std) = (vec![0.0f32; len], vec![0.0f32; len], vec![0.0f32; len]);
        let (mut log_n_terms, mut log_det_terms) = (vec![0.0f32; len], vec![0.0f32; len]);
        for k in 0..len {
            let log_std = raw_log_std[k].clamp(LOG_STD_MIN, LOG_STD_MAX);
            std[k] = exp(log_std);
            u[k] = mean[k] + std[k] * eps[k];
            a[k] = tanh(u[k]);
            log_n_terms[k] = gaussian_log_density(eps[k], log_std);
            log_det_terms[k] = log_one_minus_tanh_squared(u[k], a[k]);
        }
        let sums = |t: &[f32]| -> Vec<f32> { t.chunks(n).map(|r| r.iter().sum()).collect() };
        let log_n = sums(&log_n_terms);
        let log_prob = log_n
            .iter()
            .zip(sums(&log_det_terms))
            .map(|(l, d)| l - d)
            .collect();
        Draw {
            outs,
            eps,
            u,
            a,
            std,
            raw_log_std,
            log_n,
            log_prob,
        }
    }

    /// The policy network's layer outputs at inputs `x`.
    fn policy_forward(&self, x: &Tensor) -> Vec<Buf> {
        let params = data(&self.policy.net.params);
        manual::forward(&self.actor_layers, params, data(x), rows(x))
    }

    /// The policy's forward pass at inputs `x` with its parameters as they are now: a
    /// draw ([`Self::soft_target_value`], [`Self::policy_gradient`]) and
    /// [`Self::gaussian_of`] at the same inputs can share it (for the fast backend).
    pub fn policy_pass(&self, x: &Tensor) -> PolicyPass {
        PolicyPass {
            outs: self.policy_forward(x),
        }
    }

    /// The policy's Gaussian at inputs `x`, without gradients: mean and clamped log-std,
    /// each [B, A] row-major.
    pub fn gaussian(&self, x: &Tensor) -> (Vec<f32>, Vec<f32>) {
        self.gaussian_of(&self.policy_pass(x))
    }

    /// [`Self::gaussian`] of a forward pass.
    pub fn gaussian_of(&self, pass: &PolicyPass) -> (Vec<f32>, Vec<f32>) {
        let out = pass.outs.last().expect("output layer");
        let n = self.action;
        let (mut mean, mut log_std) = (
            Vec::with_capacity(out.len() / 2),
            Vec::with_capacity(out.len() / 2),
        );
        for row in out.chunks(2 * n) {
            mean.extend_from_slice(&row[..n]);
            log_std.extend(row[n..].iter().map(|v| v.clamp(LOG_STD_MIN, LOG_STD_MAX)));
        }
        (mean, log_std)
    }

    /// Both critics (`target` or online) on inputs `xa` = (x, a): each layer's outputs,
    /// the last `[B, 2]` with (Q_0, Q_1) per row.
    fn twin(&self, target: bool, xa: &[f32], rows: usize) -> Vec<Buf> {
        let params = data(if target {
            &self.target.params
        } else {
            &self.critic.params
        });
        manual::twin_forward(&self.critic_layers, params, xa, rows)
    }

    /// The soft value of next inputs under the targets, without gradients:
    /// `min_j Qbar_j(x', a') - w log pi(a'|x') + beta bonus(a')` with `a' ~ pi(.|x')`
    /// (`bonus`: a method's term at the same sample a', EBE-AC's information bonus;
    /// `pass`: the policy's forward pass at `x2`, if made already).
    pub fn soft_target_value(
        &mut self,
        x2: &Tensor,
        pass: Option<PolicyPass>,
        bonus: Option<&dyn PolicyBonus>,
    ) -> Tensor {
        let w = self.temperature.value();
        if self.backend == Backend::Reference {
            let next = self.policy.sample(x2, &mut self.noise);
            let b = bonus.map(|b| b.reference(&next.u, &next.gaussian_log_prob) * b.weight());
            return reference::soft_value(&self.target, x2, &next, w, b.as_ref());
        }
        let d = self.draw(x2, pass);
        let rows = d.log_n.len();
        let xa = concat(x2, &d.a, self.action);
        let outs = self.twin(true, &xa, rows);
        let q = outs.last().expect("output layer");
        let mut v: Vec<f32> = (0..rows)
            .map(|b| q[2 * b].min(q[2 * b + 1]) - w as f32 * d.log_prob[b])
            .collect();
        if let Some(b) = bonus {
            let beta = b.weight() as f32;
            let e = b.fast(Sampled {
                u: &d.u,
                log_n: &d.log_n,
            });
            v.iter_mut().zip(e.value).for_each(|(v, e)| *v += beta * e);
        }
        tensor(&v, v.len(), 1)
    }

    /// The TD target `y = r + gamma (1 - d) v(s')`.
    pub fn td_target(&self, reward: &Tensor, not_done: &Tensor, v2: &Tensor) -> Tensor {
        reward + not_done * v2 * self.gamma
    }

    /// Both critics regress to `y`: `sum_j mean (Q_j(x, a) - y)^2`. Returns (loss, mean Q).
    pub fn update_critic(&mut self, x: &Tensor, a: &Tensor, y: &Tensor) -> (f64, f64) {
        let (grad, loss, mean_q) = self.critic_gradient(x, a, y);
        self.critic_opt.step(&mut self.critic.params, &grad);
        (loss, mean_q)
    }

    /// The gradient of the critic loss of [`Self::update_critic`], the loss and mean Q.
    pub fn critic_gradient(&mut self, x: &Tensor, a: &Tensor, y: &Tensor) -> (Tensor, f64, f64) {
        if self.backend == Backend::Reference {
            let loss = reference::critic_loss(&self.critic, x, a, y);
            let xa = Tensor::cat(&[x, a], 1);
            let q = self.critic.forward_with(&self.critic.params.detach(), &xa);
            return (
                reference::gradient(&loss, &self.critic.params),
                loss.double_value(&[]),
                q.mean(Kind::Float).double_value(&[]),
            );
        }
        let y = y.contiguous();
        let y = data(&y);
        let rows = y.len();
        let xa = concat(x, data(a), self.action);
        let outs = self.twin(false, &xa, rows);
        let q = outs.last().expect("output layer");
        let (mut loss, mut sum_q) = (0.0f64, 0.0f64);
        // d/dQ_j of sum_j mean_b (Q_j - y)^2, per row (Q_0, Q_1).
        let mut dq = Buf::zeros(2 * rows);
        for (k, q) in q.iter().enumerate() {
            let e = q - y[k / 2];
            loss += (e * e) as f64 / rows as f64;
            sum_q += *q as f64;
            dq[k] = 2.0 * e / rows as f32;
        }
        let params = data(&self.critic.params);
        let grad = data_mut(&mut self.critic_grad);
        manual::twin_backward(
            &self.critic_layers,
            params,
            &xa,
            &outs,
            dq,
            rows,
            Some(grad),
            false,
        );
        (
            self.critic_grad.shallow_clone(),
            loss,
            sum_q / (2 * rows) as f64,
        )
    }

    /// The policy minimizes `mean(w log pi(a~|x) - beta bonus(a~) - min_j Q_j(x, a~))`
    /// with `a~` reparameterized and the critics held fixed (`bonus`: a method's own term,
    /// EBE-AC's information bonus; `pass`: the policy's forward pass at `x`, if made
    /// already). Returns (loss, mean log pi, mean bonus).
    pub fn update_policy(
        &mut self,
        x: &Tensor,
        pass: Option<PolicyPass>,
        bonus: Option<&dyn PolicyBonus>,
    ) -> (f64, f64, f64) {
        let g = self.policy_gradient(x, pass, bonus);
        self.policy_opt.step(&mut self.policy.net.params, &g.grad);
        (g.loss, g.log_prob, g.bonus)
    }

    /// The gradient of the policy loss of [`Self::update_policy`] (drawing the sample's
    /// noise from [`Self::noise`]) with the loss, mean log pi and mean bonus.
    pub fn policy_gradient(
        &mut self,
        x: &Tensor,
        pass: Option<PolicyPass>,
        bonus: Option<&dyn PolicyBonus>,
    ) -> PolicyGradient {
        let w = self.temperature.value();
        if self.backend == Backend::Reference {
            let s = self.policy.sample(x, &mut self.noise);
            let term = bonus.map(|b| b.reference(&s.u, &s.gaussian_log_prob));
            let weighted = term.as_ref().zip(bonus).map(|(t, b)| t * b.weight());
            let loss = reference::policy_loss(&self.critic, x, &s, w, weighted.as_ref());
            let mean = |t: &Tensor| t.mean(Kind::Float).double_value(&[]);
            return PolicyGradient {
                grad: reference::gradient(&loss, &self.policy.net.params),
                loss: loss.double_value(&[]),
                log_prob: mean(&s.log_prob),
                bonus: term.as_ref().map_or(0.0, mean),
            };
        }
        let d = self.draw(x, pass);
        let (rows, n) = (d.log_n.len(), self.action);
        let w = w as f32;
        let g = 1.0 / rows as f32;

        // The bonus's value and derivatives, weighted.
        let (mut bonus_sum, mut gu, mut gl) = (0.0f64, vec![0.0f32; rows * n], vec![0.0f32; rows]);
        let mut term_mean = 0.0;
        if let Some(b) = bonus {
            let beta = b.weight() as f32;
            let mut t = b.fast(Sampled {
                u: &d.u,
                log_n: &d.log_n,
            });
            term_mean = t.value.iter().map(|&v| v as f64).sum::<f64>() / rows.max(1) as f64;
            for v in t.value.iter_mut().chain(&mut t.d_u).chain(&mut t.d_log_n) {
                *v *= beta;
            }
            bonus_sum = t.value.iter().map(|&v| v as f64).sum();
            (gu, gl) = (t.d_u, t.d_log_n);
        }

        // The critics at (x, a~): d(-min_j Q_j)/da through the critic that is smaller.
        let xa = concat(x, &d.a, n);
        let outs = self.twin(false, &xa, rows);
        let q = outs.last().expect("output layer");
        let mut dq = Buf::zeros(2 * rows);
        let mut sum_q = 0.0f64;
        for b in 0..rows {
            let chosen = if q[2 * b] <= q[2 * b + 1] { 0 } else { 1 };
            sum_q += q[2 * b + chosen] as f64;
            dq[2 * b + chosen] = -g;
        }
        let params = data(&self.critic.params);
        let d_in = manual::twin_backward(
            &self.critic_layers,
            params,
            &xa,
            &outs,
            dq,
            rows,
            None,
            true,
        )
        .expect("input gradient");
        let x_dim = d_in.len() / rows.max(1) - n;
        let mut da = vec![0.0f32; rows * n];
        for (b, row) in d_in.chunks(x_dim + n).enumerate() {
            da[b * n..(b + 1) * n].copy_from_slice(&row[x_dim..]);
        }

        // Back through a = tanh(u), u = mean + std * eps, log std = clamp(raw).
        let mut d_out = Buf::zeros(rows * 2 * n);
        let mut sum_logp = 0.0f64;
        for b in 0..rows {
            sum_logp += d.log_prob[b] as f64;
            // d/d log N: w (through log pi) minus the bonus's own dependence.
            let dlog_n = g * w - g * gl[b];
            for i in 0..n {
                let k = b * n + i;
                let a = d.a[k];
                // d(-log det)/du = 2 tanh(u); d a/du = 1 - a^2.
                let du = da[k] * (1.0 - a * a) + g * w * 2.0 * a - g * gu[k];
                d_out[b * 2 * n + i] = du;
                let in_range = d.raw_log_std[k] >= LOG_STD_MIN && d.raw_log_std[k] <= LOG_STD_MAX;
                d_out[b * 2 * n + n + i] = if in_range {
                    du * d.std[k] * d.eps[k] - dlog_n
                } else {
                    0.0
                };
            }
        }
        let params = data(&self.policy.net.params);
        let grad = data_mut(&mut self.actor_grad);
        manual::backward(
            &self.actor_layers,
            params,
            data(x),
            &d.outs,
            d_out,
            rows,
            Some(grad),
            false,
        );
        PolicyGradient {
            grad: self.actor_grad.shallow_clone(),
            loss: (w as f64 * sum_logp - sum_q - bonus_sum) / rows as f64,
            log_prob: sum_logp / rows as f64,
            bonus: term_mean,
        }
    }

    /// Polyak averaging of the target critics: `theta_bar <- (1 - tau) theta_bar + tau theta`.
    pub fn update_target(&mut self) {
        let tau = self.tau as f32;
        let online = data(&self.critic.params);
        for (t, o) in data_mut(&mut self.target.params).iter_mut().zip(online) {
            *t += tau * (o - *t);
        }
    }

    /// One plain SAC step on inputs `x`, `x2` with actions `a` and rewards `reward`.
    pub fn step(
        &mut self,
        x: &Tensor,
        a: &Tensor,
        reward: &Tensor,
        not_done: &Tensor,
        x2: &Tensor,
    ) -> SacStats {
        let v2 = self.soft_target_value(x2, None, None);
        let y = self.td_target(reward, not_done, &v2);
        let (critic_loss, mean_q) = self.update_critic(x, a, &y);
        let (actor_loss, log_prob, _) = self.update_policy(x, None, None);
        self.temperature.update(log_prob);
        self.update_target();
        SacStats {
            critic_loss,
            actor_loss,
            mean_q,
            log_prob,
            temperature: self.temperature.value(),
        }
    }
}

/// The rows of a tensor.
fn rows(x: &Tensor) -> usize {
    x.size()[0] as usize
}

/// The rows (x, a) of inputs `x` and actions `a` (`[B, n]`, row-major).
fn concat(x: &Tensor, a: &[f32], n: usize) -> Buf {
    let x_dim = x.size()[1] as usize;
    Buf::side_by_side(data(x), x_dim, a, n)
}
