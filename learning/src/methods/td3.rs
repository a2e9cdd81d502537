//! TD3 (Fujimoto, van Hoof & Meger 2018, "Addressing Function Approximation Error in
//! Actor-Critic Methods"): a deterministic policy mu(x) = tanh(f(x)), twin critics, and
//! DDPG changed three ways. One gradient step, as in CleanRL's `td3_continuous_action.py`:
//!   target policy smoothing: a' = clip(mubar(x') + clip(sigma eps, -c, c), -1, 1)
//!   clipped double Q:        y  = r + gamma (1 - d) min_j Qbar_j(x', a')
//!   critics:                 min sum_j mean_b (Q_j(x, a) - y)^2
//!   delayed policy updates, every `POLICY_DELAY`-th step:
//!     policy:                min -mean_b Q_1(x, mu(x))
//!     targets:               Polyak of mubar and Qbar with tau
//! Acting adds N(0, 0.1^2) to mu(x) (the spec's head, `common::method`). The update is
//! written on autograd as these equations: it is the readable loss and the only path (no
//! hand-written fast pass). The paper's hyperparameters are constants here; the networks,
//! gamma, tau, the learning rate and the batch come from the config as for every method.

use super::{restore, saved_values, Learner, PolicyWeights, Stats};
use crate::batch::{Batch, Dims};
use crate::nets::{standard_normal, Mlp, TwinCritic};
use crate::optim::Adam;
use crate::reference::{critic_loss, gradient};
use common::config::Config;
use common::policy::PolicyLayout;
use common::Rng;
use std::collections::BTreeMap;
use tch::{Kind, Tensor};

/// The target policy's smoothing noise sigma, and its clip c (in action units).
pub const POLICY_NOISE: f64 = 0.2;
pub const NOISE_CLIP: f64 = 0.5;
/// The policy and the targets are updated every this many critic updates.
pub const POLICY_DELAY: i64 = 2;

pub struct Td3 {
    /// mu's pre-tanh network f, and its target's parameters.
    actor: Mlp,
    actor_target: Tensor,
    critic: TwinCritic,
    critic_target: TwinCritic,
    actor_opt: Adam,
    critic_opt: Adam,
    /// The target policy's smoothing noise.
    noise: Rng,
    gamma: f64,
    tau: f64,
    layout: PolicyLayout,
    /// The policy loss of the last delayed update (reported between them).
    actor_loss: f64,
}

impl Td3 {
    pub fn new(cfg: &Config, d: Dims, rng: &mut Rng) -> Self {
        let layout = PolicyLayout {
            normalized: false,
            ..cfg.policy_layouts(d.state, d.z, d.action).remove(0)
        };
        let actor = Mlp::new(&layout.sizes(), rng);
        let critic = TwinCritic::new(d.state + d.action, &cfg.network.critic_hidden, rng);
        Self {
            actor_target: actor.params.detach().copy(),
            critic_target: critic.clone_detached(),
            actor_opt: Adam::new(&actor.params, cfg.algo.lr),
            critic_opt: Adam::new(&critic.params, cfg.algo.lr),
            noise: Rng::derive(rng.next_u64(), 0x7d3),
            gamma: cfg.algo.gamma,
            tau: cfg.algo.tau,
            layout,
            actor_loss: 0.0,
            actor,
            critic,
        }
    }

    /// mu(x) with actor parameters `params`.
    fn mu(&self, params: &Tensor, x: &Tensor) -> Tensor {
        self.actor.forward_with(params, x).tanh()
    }

    /// The TD target y with the smoothed target action (no gradient).
    fn target(&mut self, b: &Batch) -> Tensor {
        let _no_grad = tch::no_grad_guard();
        let eps = standard_normal(&mut self.noise, &b.a.size()) * POLICY_NOISE;
        let a2 = (self.mu(&self.actor_target, &b.s2) + eps.clamp(-NOISE_CLIP, NOISE_CLIP))
            .clamp(-1.0, 1.0);
        let q2 = TwinCritic::min(&self.critic_target.forward(&Tensor::cat(&[&b.s2, &a2], 1)));
        &b.reward + &b.not_done * q2 * self.gamma
    }

    /// The policy loss -mean_b Q_1(x, mu(x)), the critics held fixed.
    fn policy_loss(&self, x: &Tensor) -> Tensor {
        let xa = Tensor::cat(&[x, &self.mu(&self.actor.params, x)], 1);
        let q = self.critic.forward_with(&self.critic.params.detach(), &xa);
        -q.get(0).mean(Kind::Float)
    }

    /// `target <- target + tau (online - target)`.
    fn polyak(target: &Tensor, online: &Tensor, tau: f64) {
        let _no_grad = tch::no_grad_guard();
        let moved = target * (1.0 - tau) + online.detach() * tau;
        target.shallow_clone().copy_(&moved);
    }
}

impl Learner for Td3 {
    fn update(&mut self, b: &Batch) -> Stats {
        let y = self.target(b);
        let loss = critic_loss(&self.critic, &b.s, &b.a, &y);
        let grad = gradient(&loss, &self.critic.params);
        self.critic_opt.step(&mut self.critic.params, &grad);
        let mean_q = {
            let _no_grad = tch::no_grad_guard();
            let q = self.critic.forward(&Tensor::cat(&[&b.s, &b.a], 1));
            q.mean(Kind::Float).double_value(&[])
        };
        if self.critic_opt.t % POLICY_DELAY == 0 {
            let loss = self.policy_loss(&b.s);
            let grad = gradient(&loss, &self.actor.params);
            self.actor_opt.step(&mut self.actor.params, &grad);
            self.actor_loss = loss.double_value(&[]);
            Self::polyak(&self.actor_target, &self.actor.params, self.tau);
            Self::polyak(&self.critic_target.params, &self.critic.params, self.tau);
        }
        vec![
            ("critic_loss", loss.double_value(&[])),
            ("actor_loss", self.actor_loss),
            ("mean_q", mean_q),
        ]
    }

    fn policies(&self) -> Vec<PolicyWeights> {
        let weights = Vec::<f32>::try_from(&self.actor.params.detach())
            .expect("the policy's parameters are one f32 tensor");
        vec![PolicyWeights {
            layout: self.layout.clone(),
            weights,
        }]
    }

    fn state(&self) -> Vec<(String, Tensor)> {
        let counters = [self.actor_opt.t, self.critic_opt.t].map(|t| t as f64);
        let noise = self.noise.state().map(|w| w as i64);
        [
            ("actor", self.actor.params.detach().copy()),
            ("actor_target", self.actor_target.copy()),
            ("critic", self.critic.params.detach().copy()),
            ("critic_target", self.critic_target.params.copy()),
            ("actor_adam_m", self.actor_opt.m.copy()),
            ("actor_adam_v", self.actor_opt.v.copy()),
            ("critic_adam_m", self.critic_opt.m.copy()),
            ("critic_adam_v", self.critic_opt.v.copy()),
            (
                "counters",
                Tensor::from_slice(&[counters[0], counters[1], self.actor_loss]),
            ),
            ("noise", Tensor::from_slice(&noise)),
        ]
        .into_iter()
        .map(|(name, t)| (format!("td3.{name}"), t))
        .collect()
    }

    fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()> {
        for (name, live) in [
            ("actor", &self.actor.params),
            ("actor_target", &self.actor_target),
            ("critic", &self.critic.params),
            ("critic_target", &self.critic_target.params),
            ("actor_adam_m", &self.actor_opt.m),
            ("actor_adam_v", &self.actor_opt.v),
            ("critic_adam_m", &self.critic_opt.m),
            ("critic_adam_v", &self.critic_opt.v),
        ] {
            restore(state, &format!("td3.{name}"), live)?;
        }
        let [actor_t, critic_t, actor_loss]: [f64; 3] = saved_values(state, "td3.counters")?;
        (self.actor_opt.t, self.critic_opt.t, self.actor_loss) =
            (actor_t as i64, critic_t as i64, actor_loss);
        let words: [i64; 6] = saved_values(state, "td3.noise")?;
        self.noise = Rng::from_state(words.map(|w| w as u64));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::random_transitions;
    use common::config::Method;
    use common::policy::{Head, Policy};

    fn td3() -> (Td3, Batch) {
        let mut cfg = Config::default();
        cfg.algo.method = Method::Td3;
        cfg.network.actor_hidden = vec![16, 16];
        cfg.network.critic_hidden = vec![16, 16];
        let d = Dims {
            state: 5,
            z: 2,
            action: 3,
            skill: 0,
        };
        let mut rng = Rng::new(7);
        let batch = Batch::new(&random_transitions(32, &mut rng), &d, cfg.algo.gamma);
        (Td3::new(&cfg, d, &mut rng), batch)
    }

    /// The central difference of `loss` along parameter `i` of `params`.
    fn numeric(params: &Tensor, i: i64, loss: &dyn Fn() -> f64) -> f64 {
        let h = 1e-2;
        let _no_grad = tch::no_grad_guard();
        let at = params.get(i);
        let x = at.double_value(&[]);
        let _ = at.shallow_clone().fill_(x + h);
        let up = loss();
        let _ = at.shallow_clone().fill_(x - h);
        let down = loss();
        let _ = at.shallow_clone().fill_(x);
        (up - down) / (2.0 * h)
    }

    fn assert_close(analytic: f64, numeric: f64, what: &str) {
        assert!(
            (analytic - numeric).abs() <= 2e-2 * numeric.abs().max(1e-2),
            "{what}: autograd {analytic}, finite difference {numeric}"
        );
    }

    #[test]
    fn the_losses_gradients_match_finite_differences() {
        let (mut t, b) = td3();
        let y = t.target(&b);
        let critic = gradient(&critic_loss(&t.critic, &b.s, &b.a, &y), &t.critic.params);
        let policy = gradient(&t.policy_loss(&b.s), &t.actor.params);
        for i in [0, 7, 40, 100] {
            let g = critic.get(i).double_value(&[]);
            let f = numeric(&t.critic.params, i, &|| {
                critic_loss(&t.critic, &b.s, &b.a, &y).double_value(&[])
            });
            assert_close(g, f, &format!("critic parameter {i}"));
            let g = policy.get(i).double_value(&[]);
            let f = numeric(&t.actor.params, i, &|| {
                t.policy_loss(&b.s).double_value(&[])
            });
            assert_close(g, f, &format!("policy parameter {i}"));
        }
    }

    #[test]
    fn the_target_is_the_clipped_double_q_of_the_smoothed_target_action() {
        let (mut t, b) = td3();
        let noise = t.noise.clone();
        let y = t.target(&b);
        // By hand, from the same noise: a' = clip(mubar(x') + clip(0.2 eps, -0.5, 0.5)).
        let mut again = noise;
        let eps = standard_normal(&mut again, &b.a.size()) * POLICY_NOISE;
        let a2 = (t.actor.forward_with(&t.actor_target, &b.s2).tanh()
            + eps.clamp(-NOISE_CLIP, NOISE_CLIP))
        .clamp(-1.0, 1.0);
        let q = t.critic_target.forward(&Tensor::cat(&[&b.s2, &a2], 1));
        let (q1, q2) = (q.get(0).view([-1, 1]), q.get(1).view([-1, 1]));
        let want = &b.reward + &b.not_done * q1.minimum(&q2) * t.gamma;
        let diff = (y - want).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "{diff}");
    }

    #[test]
    fn the_policy_and_targets_move_every_second_step_and_the_export_acts_mu() {
        let (mut t, b) = td3();
        let (actor, target) = (
            t.actor.params.detach().copy(),
            t.critic_target.params.copy(),
        );
        let critic = t.critic.params.detach().copy();
        let moved = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]) > 0.0;
        t.update(&b);
        assert!(
            moved(&critic, &t.critic.params),
            "the critics move every step"
        );
        assert!(
            !moved(&actor, &t.actor.params),
            "no policy update at step 1"
        );
        assert!(
            !moved(&target, &t.critic_target.params),
            "no target update at step 1"
        );
        t.update(&b);
        assert!(moved(&actor, &t.actor.params), "a policy update at step 2");
        assert!(
            moved(&target, &t.critic_target.params),
            "a target update at step 2"
        );
        // What actors run: the pure-Rust forward of the exported weights is mu.
        let p = t.policies().remove(0);
        assert_eq!(p.layout.head, Head::Deterministic { noise: 0.1 });
        let mut rust = Policy::new(p.layout, p.weights).unwrap();
        let x = b.s.get(0);
        let mu = Vec::<f32>::try_from(&t.mu(&t.actor.params, &x.view([1, -1])).view([-1])).unwrap();
        let mut a = vec![0.0; 3];
        rust.act(&Vec::<f32>::try_from(&x).unwrap(), None, &mut a);
        for (m, a) in mu.iter().zip(&a) {
            assert!((m - a).abs() < 1e-5, "{mu:?} vs {a:?}");
        }
    }
}
