//! One SAC v2 agent (Haarnoja et al. 2018): a tanh-Gaussian policy, twin critics with
//! Polyak targets and an entropy temperature. Every method is built from these pieces; each
//! piece reads like its equation, and the methods add their own reward terms.

use crate::nets::{GaussianPolicy, PolicySample, TwinCritic};
use crate::optim::{Adam, Temperature};
use common::config::{AlgoConfig, NetworkConfig};
use common::Rng;
use tch::Tensor;

/// Scalars of one agent's step, for the metrics.
#[derive(Clone, Copy, Debug, Default)]
pub struct SacStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub mean_q: f64,
    pub log_prob: f64,
    pub temperature: f64,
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
    gamma: f64,
    tau: f64,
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
            policy,
            critic,
            target,
            temperature,
            noise: Rng::new(rng.next_u64()),
            gamma: algo.gamma,
            tau: algo.tau,
        }
    }

    /// The soft value of next inputs under the targets, without gradients:
    /// `min_j Qbar_j(x', a') - w log pi(a'|x')` with `a' ~ pi(.|x')`; also the sample.
    pub fn soft_target_value(&mut self, x2: &Tensor) -> (Tensor, PolicySample) {
        let _guard = tch::no_grad_guard();
        let next = self.policy.sample(x2, &mut self.noise);
        let q = TwinCritic::min(&self.target.forward(&Tensor::cat(&[x2, &next.action], 1)));
        let v = q - &next.log_prob * self.temperature.value();
        (v, next)
    }

    /// The TD target `y = r + gamma (1 - d) v(s')`.
    pub fn td_target(&self, reward: &Tensor, not_done: &Tensor, v2: &Tensor) -> Tensor {
        reward + not_done * v2 * self.gamma
    }

    /// Both critics regress to `y`: `sum_j mean (Q_j(x, a) - y)^2`. Returns (loss, mean Q).
    pub fn update_critic(&mut self, x: &Tensor, a: &Tensor, y: &Tensor) -> (f64, f64) {
        let q = self.critic.forward(&Tensor::cat(&[x, a], 1)); // [2, B]
        let loss = (&q - y.view([1, -1]))
            .square()
            .mean_dim(1, false, tch::Kind::Float)
            .sum(tch::Kind::Float);
        let grad = Tensor::run_backward(&[&loss], &[&self.critic.params], false, false);
        self.critic_opt.step(&self.critic.params, &grad[0]);
        (
            loss.double_value(&[]),
            q.mean(tch::Kind::Float).double_value(&[]),
        )
    }

    /// The policy minimizes `mean(w log pi(a~|x) - bonus(a~) - min_j Q_j(x, a~))` with
    /// `a~` reparameterized and the critics held fixed; `bonus` adds a method's own term
    /// (EBE-AC's information bonus). Returns (loss, mean log pi).
    pub fn update_policy(
        &mut self,
        x: &Tensor,
        bonus: impl FnOnce(&PolicySample) -> Option<Tensor>,
    ) -> (f64, f64) {
        let sample = self.policy.sample(x, &mut self.noise);
        let critic = self.critic.params.detach();
        let q = TwinCritic::min(
            &self
                .critic
                .forward_with(&critic, &Tensor::cat(&[x, &sample.action], 1)),
        );
        let mut objective = &sample.log_prob * self.temperature.value() - q;
        if let Some(b) = bonus(&sample) {
            objective = objective - b;
        }
        let loss = objective.mean(tch::Kind::Float);
        let grad = Tensor::run_backward(&[&loss], &[&self.policy.net.params], false, false);
        self.policy_opt.step(&self.policy.net.params, &grad[0]);
        let log_prob = sample.log_prob.mean(tch::Kind::Float).double_value(&[]);
        (loss.double_value(&[]), log_prob)
    }

    /// Polyak averaging of the target critics: `theta_bar <- (1 - tau) theta_bar + tau theta`.
    pub fn update_target(&mut self) {
        let _guard = tch::no_grad_guard();
        let _ = self.target.params.lerp_(&self.critic.params, self.tau);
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
        let (v2, _) = self.soft_target_value(x2);
        let y = self.td_target(reward, not_done, &v2);
        let (critic_loss, mean_q) = self.update_critic(x, a, &y);
        let (actor_loss, log_prob) = self.update_policy(x, |_| None);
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
