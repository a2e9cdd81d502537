//! EBE-AC (`docs/algorithms.md`): two SAC agents trained off-policy from one
//! replay buffer.
//!   pi_s(a | s)    -- plain SAC with temperature w_s; the deployed, evaluated policy.
//!   pi_z(a | s, z) -- explores with the information bonus i(s, a) under an entropy bound.
//! Actors act with pi_z with probability epsilon, so the behaviour policy is the mixture
//! pi_b = (1 - eps) pi_s + eps pi_z, and the bonus is the pointwise mutual information
//!   i(s, a) = log pi_z(a | s, z) - log pi_b(a | s)  <=  -log eps,
//! with pi_s's parameters detached (gradients reach pi_z only). Estimator "kl":
//! i = log pi_z - log pi_s. The tanh corrections of both log-densities are the same
//! function of the pre-squash sample u, so i is computed from the Gaussian parts at u.
//!
//! One gradient step, on one batch for all parts, every part reading pi_s as it stands
//! at the start of the step (so pi_s's forward passes at s' and s serve its own step and
//! the bonus of pi_z's):
//!   1. Q_z: y = r + gamma (1 - d) (min_j Qbar_z^j(s', z', a') + beta i(s', a') - w_z log pi_z(a' | s', z')), a' ~ pi_z
//!   2. pi_z: min  w_z log pi_z(a~) - beta i(s, a~) - min_j Q_z^j(s, z, a~)
//!   3. w_z toward H(pi_z) >= -|A| (if "auto"; a fixed w_z = 0 is the D.5 ablation).
//!   4. SAC step of Q_s, pi_s, w_s.
//!   5. With DIAYN: r += lambda_D r_D for both agents, and a discriminator step.
//!   6. Polyak averaging of both target critics.

use super::diayn::Skills;
use super::{agent_state, export, load_agent, temperature, Learner, PolicyWeights, Stats};
use crate::agent::{Bonus, PolicyBonus, SacAgent, Sampled};
use crate::batch::{input, Batch, Dims};
use crate::elementwise::{exp, ln};
use crate::nets::gaussian_log_density;
use common::config::{Config, MiEstimator, Schedule, TemperatureSetting};
use common::Rng;
use std::collections::BTreeMap;
use tch::{Kind, Tensor};

pub struct EbeAc {
    /// pi_s on s (and k with DIAYN).
    pi_s: SacAgent,
    /// pi_z on (s, z) (and k with DIAYN).
    pi_z: SacAgent,
    skills: Option<Skills>,
    epsilon: Schedule,
    eps_now: f64,
    beta: f64,
    estimator: MiEstimator,
}

impl EbeAc {
    pub fn new(cfg: &Config, d: Dims, rng: &mut Rng) -> Self {
        let with_skills = cfg.algo.method.spec().skills;
        let k = if with_skills { d.skill } else { 0 };
        let w_s = temperature(cfg, TemperatureSetting::Auto, d.action);
        let w_z = temperature(cfg, cfg.ebe.w_z, d.action);
        let pi_s = SacAgent::new(d.state + k, d.action, &cfg.network, &cfg.algo, w_s, rng);
        let pi_z = SacAgent::new(
            d.state + d.z + k,
            d.action,
            &cfg.network,
            &cfg.algo,
            w_z,
            rng,
        );
        Self {
            pi_s,
            pi_z,
            skills: with_skills.then(|| Skills::new(cfg, d, rng)),
            eps_now: cfg.ebe.epsilon.at(0.0),
            epsilon: cfg.ebe.epsilon.clone(),
            beta: cfg.ebe.mi_weight,
            estimator: cfg.ebe.mi_estimator,
        }
    }
}

/// The information bonus i at pre-squash samples `u` of pi_z (with log N_z(u) = `log_n_z`),
/// pi_s's Gaussian (mean, log-std, of [`SacAgent::gaussian`]) taken at the same rows and
/// held fixed; with the derivatives of i in u and in log N_z, which carry the gradient
/// into pi_z only:
///   mixture: i = log N_z - logsumexp(log(1-eps) + log N_s(u), log eps + log N_z)
///            di/dlog N_z = p_s,  di/du = p_s (u - mu_s) / sigma_s^2,
///            p_s = (1-eps) N_s / ((1-eps) N_s + eps N_z), the posterior of "pi_s acted";
///   kl:      i = log N_z - log N_s,  di/dlog N_z = 1,  di/du = (u - mu_s) / sigma_s^2.
/// (The tanh corrections of both densities are the same function of u and cancel.)
pub fn information(
    (mean, log_std): &(Vec<f32>, Vec<f32>),
    estimator: MiEstimator,
    eps: f64,
    s: Sampled,
) -> Bonus {
    let rows = s.log_n.len();
    let n = s.u.len() / rows.max(1);
    let (log_keep, log_eps) = ((1.0 - eps).ln() as f32, eps.ln() as f32);
    // Flat loops that vectorize: per entry (u - mu_s) / sigma_s^2 and log N_s's term;
    // per row log N_s, then the value of i and its weight.
    let (mut scaled, mut terms) = (vec![0.0f32; s.u.len()], vec![0.0f32; s.u.len()]);
    for ((((scaled, term), &u), &mu), &log_sigma) in scaled
        .iter_mut()
        .zip(&mut terms)
        .zip(s.u)
        .zip(mean)
        .zip(log_std)
    {
        let inv_std = exp(-log_sigma);
        let z = (u - mu) * inv_std;
        *scaled = z * inv_std;
        *term = gaussian_log_density(z, log_sigma);
    }
    let log_n_s: Vec<f32> = terms.chunks(n).map(|t| t.iter().sum()).collect();
    let (mut value, mut weight) = (vec![0.0f32; rows], vec![1.0f32; rows]);
    match estimator {
        MiEstimator::Kl => {
            for ((v, &log_n_z), &log_n_s) in value.iter_mut().zip(s.log_n).zip(&log_n_s) {
                *v = log_n_z - log_n_s;
            }
        }
        MiEstimator::Mixture => {
            for (((v, w), &log_n_z), &log_n_s) in
                value.iter_mut().zip(&mut weight).zip(s.log_n).zip(&log_n_s)
            {
                let (a, z) = (log_keep + log_n_s, log_eps + log_n_z);
                let top = a.max(z);
                let lse = top + ln(exp(a - top) + exp(z - top));
                *w = exp(a - lse);
                *v = log_n_z - lse;
            }
        }
    }
    for (row, w) in scaled.chunks_mut(n).zip(&weight) {
        row.iter_mut().for_each(|v| *v *= w);
    }
    Bonus {
        value,
        d_u: scaled,
        d_log_n: weight,
    }
}

/// EBE-AC's information bonus i(s, a) as pi_z's [`PolicyBonus`]: pi_s at inputs `x_s`
/// (of the same batch rows; its Gaussian there `gaussian`), weighted by beta.
struct Information<'a> {
    pi_s: &'a SacAgent,
    estimator: MiEstimator,
    eps: f64,
    beta: f64,
    x_s: &'a Tensor,
    gaussian: &'a (Vec<f32>, Vec<f32>),
}

impl PolicyBonus for Information<'_> {
    fn weight(&self) -> f64 {
        self.beta
    }

    fn fast(&self, s: Sampled) -> Bonus {
        information(self.gaussian, self.estimator, self.eps, s)
    }

    fn reference(&self, u: &Tensor, log_n: &Tensor) -> Tensor {
        crate::reference::information(
            &self.pi_s.policy,
            self.estimator,
            self.eps,
            self.x_s,
            u,
            log_n,
        )
    }
}

impl Learner for EbeAc {
    fn update(&mut self, b: &Batch) -> Stats {
        let (x_s, x_s2, x_z, x_z2) = if self.skills.is_some() {
            (
                input(&[&b.s, &b.k]),
                input(&[&b.s2, &b.k]),
                input(&[&b.s, &b.z, &b.k]),
                input(&[&b.s2, &b.z2, &b.k]),
            )
        } else {
            (
                b.s.shallow_clone(),
                b.s2.shallow_clone(),
                input(&[&b.s, &b.z]),
                input(&[&b.s2, &b.z2]),
            )
        };
        // 5. (first half) The reward both agents see.
        let r_d = self.skills.as_ref().map(|sk| sk.pseudo_reward(b));
        let reward = match (&self.skills, &r_d) {
            (Some(sk), Some(r_d)) => sk.reward(b, r_d),
            _ => b.reward.shallow_clone(),
        };

        // pi_s as it stands: its forward passes at s' and s, for the bonus and its own step.
        let (pass_s2, pass_s) = (self.pi_s.policy_pass(&x_s2), self.pi_s.policy_pass(&x_s));
        let (gaussian_s2, gaussian_s) = (
            self.pi_s.gaussian_of(&pass_s2),
            self.pi_s.gaussian_of(&pass_s),
        );
        let (next, now) = [(&x_s2, &gaussian_s2), (&x_s, &gaussian_s)]
            .map(|(x_s, gaussian)| Information {
                pi_s: &self.pi_s,
                estimator: self.estimator,
                eps: self.eps_now,
                beta: self.beta,
                x_s,
                gaussian,
            })
            .into();

        // 1. Q_z with the information bonus in its soft value:
        //    v_z(s') = min_j Qbar_z^j(s', z', a') + beta i(s', a') - w_z log pi_z(a'|s', z').
        let v2_z = self.pi_z.soft_target_value(&x_z2, None, Some(&next));
        let y_z = self.pi_z.td_target(&reward, &b.not_done, &v2_z);
        let (critic_z_loss, mean_q_z) = self.pi_z.update_critic(&x_z, &b.a, &y_z);

        // 2. pi_z maximizes Q_z + beta i - w_z log pi_z.
        let (actor_z_loss, log_prob_z, mi) = self.pi_z.update_policy(&x_z, None, Some(&now));

        // 3. w_z.
        self.pi_z.temperature.update(log_prob_z);

        // 4. SAC step of Q_s, pi_s, w_s, on the passes made above.
        let v2_s = self.pi_s.soft_target_value(&x_s2, Some(pass_s2), None);
        let y_s = self.pi_s.td_target(&reward, &b.not_done, &v2_s);
        let (critic_loss, mean_q) = self.pi_s.update_critic(&x_s, &b.a, &y_s);
        let (actor_loss, log_prob, _) = self.pi_s.update_policy(&x_s, Some(pass_s), None);
        self.pi_s.temperature.update(log_prob);

        // 5. (second half) The discriminator.
        let disc_loss = self.skills.as_mut().map(|sk| sk.update(b));

        // 6. Targets.
        self.pi_s.update_target();
        self.pi_z.update_target();

        let mut stats = vec![
            ("critic_loss", critic_loss),
            ("actor_loss", actor_loss),
            ("temperature", self.pi_s.temperature.value()),
            ("mean_q", mean_q),
            ("log_prob", log_prob),
            ("critic_z_loss", critic_z_loss),
            ("actor_z_loss", actor_z_loss),
            ("temperature_z", self.pi_z.temperature.value()),
            ("mean_q_z", mean_q_z),
            ("log_prob_z", log_prob_z),
            ("mi", mi),
            ("epsilon", self.eps_now),
        ];
        if let (Some(l), Some(r_d)) = (disc_loss, r_d) {
            stats.push(("disc_loss", l));
            stats.push(("diayn_reward", r_d.mean(Kind::Float).double_value(&[])));
        }
        stats
    }

    fn policies(&self) -> Vec<PolicyWeights> {
        vec![export(&self.pi_s), export(&self.pi_z)]
    }

    fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        agent_state("pi_s", &self.pi_s, &mut out);
        agent_state("pi_z", &self.pi_z, &mut out);
        if let Some(sk) = &self.skills {
            sk.state(&mut out);
        }
        out
    }

    fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()> {
        load_agent("pi_s", &mut self.pi_s, state)?;
        load_agent("pi_z", &mut self.pi_z, state)?;
        match &mut self.skills {
            Some(sk) => sk.load(state),
            None => Ok(()),
        }
    }

    fn set_progress(&mut self, fraction: f64) {
        self.eps_now = self.epsilon.at(fraction);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ebe(estimator: MiEstimator) -> EbeAc {
        let mut cfg = Config::default();
        cfg.algo.method = common::config::Method::EbeAc;
        cfg.ebe.mi_estimator = estimator;
        let d = Dims {
            state: 6,
            z: 3,
            action: 2,
            skill: 0,
        };
        EbeAc::new(&cfg, d, &mut Rng::new(7))
    }

    fn random(rng: &mut Rng, n: usize, scale: f64) -> Vec<f32> {
        (0..n).map(|_| (scale * rng.normal()) as f32).collect()
    }

    #[test]
    fn information_is_bounded_by_minus_log_epsilon() {
        let e = ebe(MiEstimator::Mixture);
        let mut rng = Rng::new(1);
        for eps in [0.05, 0.1, 0.5] {
            let x_s = Tensor::from_slice(&random(&mut rng, 512 * 6, 3.0)).view([512, 6]);
            let u = random(&mut rng, 512 * 2, 5.0);
            let log_n = random(&mut rng, 512, 20.0);
            let i = information(
                &e.pi_s.gaussian(&x_s),
                MiEstimator::Mixture,
                eps,
                Sampled {
                    u: &u,
                    log_n: &log_n,
                },
            );
            let max = i.value.iter().cloned().fold(f32::MIN, f32::max) as f64;
            assert!(
                max <= -eps.ln() + 1e-5,
                "eps {eps}: max i {max} > {}",
                -eps.ln()
            );
            assert!(
                i.d_log_n.iter().all(|&p| (0.0..=1.0).contains(&p)),
                "a posterior weight"
            );
        }
    }

    #[test]
    fn information_derivatives_match_finite_differences() {
        // The derivatives are what carries the gradient into pi_z (pi_s is held fixed:
        // `information` reads pi_s's parameters and returns no gradient for them).
        for estimator in [MiEstimator::Mixture, MiEstimator::Kl] {
            let e = ebe(estimator);
            let mut rng = Rng::new(2);
            let x_s = Tensor::from_slice(&random(&mut rng, 8 * 6, 1.0)).view([8, 6]);
            let u = random(&mut rng, 16, 1.0);
            let log_n = random(&mut rng, 8, 1.0);
            let gaussian = e.pi_s.gaussian(&x_s);
            let at = |u: &[f32], l: &[f32]| {
                information(&gaussian, estimator, 0.1, Sampled { u, log_n: l })
            };
            let base = at(&u, &log_n);
            let h = 1e-2f32;
            for k in 0..16 {
                let (mut up, mut dn) = (u.clone(), u.clone());
                up[k] += h;
                dn[k] -= h;
                let fd = (at(&up, &log_n).value[k / 2] - at(&dn, &log_n).value[k / 2]) / (2.0 * h);
                assert!(
                    (fd - base.d_u[k]).abs() < 2e-3,
                    "{estimator:?} d_u[{k}]: {fd} vs {}",
                    base.d_u[k]
                );
            }
            for r in 0..8 {
                let (mut up, mut dn) = (log_n.clone(), log_n.clone());
                up[r] += h;
                dn[r] -= h;
                let fd = (at(&u, &up).value[r] - at(&u, &dn).value[r]) / (2.0 * h);
                assert!(
                    (fd - base.d_log_n[r]).abs() < 2e-3,
                    "{estimator:?} d_log_n[{r}]"
                );
            }
        }
    }

    #[test]
    fn the_bonus_moves_pi_z_and_leaves_pi_s() {
        let mut e = ebe(MiEstimator::Mixture);
        let mut rng = Rng::new(4);
        let x_s = Tensor::from_slice(&random(&mut rng, 64 * 6, 1.0)).view([64, 6]);
        let x_z = Tensor::from_slice(&random(&mut rng, 64 * 9, 1.0)).view([64, 9]);
        let (before_s, before_z) = (
            e.pi_s.policy.net.params.copy(),
            e.pi_z.policy.net.params.copy(),
        );
        let gaussian = e.pi_s.gaussian(&x_s);
        let bonus = Information {
            pi_s: &e.pi_s,
            estimator: MiEstimator::Mixture,
            eps: 0.1,
            beta: 1.0,
            x_s: &x_s,
            gaussian: &gaussian,
        };
        e.pi_z.update_policy(&x_z, None, Some(&bonus));
        assert!(
            e.pi_s.policy.net.params.equal(&before_s),
            "pi_s untouched by pi_z's bonus"
        );
        assert!(!e.pi_z.policy.net.params.equal(&before_z), "pi_z moved");
    }

    #[test]
    fn an_update_gives_finite_stats_for_every_ebe_variant() {
        for method in [
            common::config::Method::EbeAc,
            common::config::Method::EbeAcDiayn,
        ] {
            let mut cfg = Config::default();
            cfg.algo.method = method;
            let d = Dims {
                state: 6,
                z: 3,
                action: 2,
                skill: 5,
            };
            let mut e = EbeAc::new(&cfg, d, &mut Rng::new(7));
            let ts = crate::batch::random_transitions(32, &mut Rng::new(3));
            let stats = e.update(&Batch::new(&ts, &d, 0.99));
            assert!(stats.iter().all(|(_, v)| v.is_finite()), "{stats:?}");
            let mi = stats.iter().find(|(k, _)| *k == "mi").unwrap().1;
            assert!(mi.is_finite());
            assert!(mi <= -(0.1f64.ln()) + 1e-6);
            assert_eq!(e.policies().len(), 2, "pi_s and pi_z are broadcast");
            assert_eq!(
                stats.iter().any(|(k, _)| *k == "disc_loss"),
                method.spec().skills
            );
        }
    }
}
