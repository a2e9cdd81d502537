//! The fast hand-written passes held to the readable autograd losses of
//! `learning::reference`: the same losses and gradients piece by piece (an agent of each
//! backend from the same seed draws the same noise), and whole updates of every method
//! that stay together over many steps.

use common::config::{AlgoConfig, Backend, Config, Method, MiEstimator, NetworkConfig};
use common::Rng;
use learning::agent::{Bonus, PolicyBonus, SacAgent, Sampled};
use learning::batch::{random_transitions, Batch, Dims};
use learning::methods::{self, diayn::Skills, ebe_ac::information};
use learning::optim::Temperature;
use tch::Tensor;

fn randn(rng: &mut Rng, rows: i64, cols: i64, scale: f64) -> Tensor {
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| (scale * rng.normal()) as f32)
        .collect();
    Tensor::from_slice(&v).view([rows, cols])
}

fn close(a: &Tensor, b: &Tensor, tol: f64, what: &str) {
    let err = (a - b).abs().max().double_value(&[]);
    let scale = b.abs().max().double_value(&[]).max(1e-3);
    assert!(
        err <= tol * scale,
        "{what}: max error {err} (scale {scale})"
    );
}

fn agent(hidden: Vec<usize>, backend: Backend) -> SacAgent {
    let net = NetworkConfig {
        actor_hidden: vec![32, 24],
        critic_hidden: hidden,
        discriminator_hidden: vec![16],
    };
    let algo = AlgoConfig {
        backend,
        ..AlgoConfig::default()
    };
    SacAgent::new(9, 3, &net, &algo, Temperature::Fixed(0.3), &mut Rng::new(2))
}

/// EBE-AC's information bonus of pi_s `pi_s` at inputs `x_s`, weight 0.7.
struct Info<'a> {
    pi_s: &'a SacAgent,
    estimator: MiEstimator,
    x_s: &'a Tensor,
}

impl PolicyBonus for Info<'_> {
    fn weight(&self) -> f64 {
        0.7
    }
    fn fast(&self, s: Sampled) -> Bonus {
        information(&self.pi_s.gaussian(self.x_s), self.estimator, 0.1, s)
    }
    fn reference(&self, u: &Tensor, log_n: &Tensor) -> Tensor {
        learning::reference::information(&self.pi_s.policy, self.estimator, 0.1, self.x_s, u, log_n)
    }
}

#[test]
fn critic_gradient_matches_the_reference() {
    for hidden in [vec![16], vec![16, 8]] {
        let (mut fast, mut reference) = (
            agent(hidden.clone(), Backend::Fast),
            agent(hidden, Backend::Reference),
        );
        let mut rng = Rng::new(4);
        let (x, act, y) = (
            randn(&mut rng, 64, 9, 1.0),
            randn(&mut rng, 64, 3, 0.5),
            randn(&mut rng, 64, 1, 2.0),
        );
        let (grad, loss, mean_q) = fast.critic_gradient(&x, &act, &y);
        let (want, want_loss, want_q) = reference.critic_gradient(&x, &act, &y);
        assert!((loss - want_loss).abs() < 1e-4 * want_loss.abs().max(1.0));
        assert!((mean_q - want_q).abs() < 1e-4 * want_q.abs().max(1.0));
        close(&grad, &want, 1e-4, "critic gradient");
    }
}

#[test]
fn policy_gradient_matches_the_reference_with_and_without_a_bonus() {
    let pi_s = agent(vec![16], Backend::Fast);
    let mut rng = Rng::new(5);
    let x = randn(&mut rng, 128, 9, 1.0);
    for estimator in [None, Some(MiEstimator::Mixture), Some(MiEstimator::Kl)] {
        let (mut fast, mut reference) = (
            agent(vec![16], Backend::Fast),
            agent(vec![16], Backend::Reference),
        );
        let info = estimator.map(|estimator| Info {
            pi_s: &pi_s,
            estimator,
            x_s: &x,
        });
        let bonus = info.as_ref().map(|b| b as &dyn PolicyBonus);
        let (got, want) = (
            fast.policy_gradient(&x, None, bonus),
            reference.policy_gradient(&x, None, bonus),
        );
        let what = format!("policy gradient, bonus {estimator:?}");
        for (a, b) in [
            (got.loss, want.loss),
            (got.log_prob, want.log_prob),
            (got.bonus, want.bonus),
        ] {
            assert!(
                (a - b).abs() < 1e-4 * b.abs().max(1.0),
                "{what}: {a} vs {b}"
            );
        }
        close(&got.grad, &want.grad, 1e-4, &what);
    }
}

#[test]
fn soft_target_value_matches_the_reference() {
    let pi_s = agent(vec![16], Backend::Fast);
    let mut rng = Rng::new(6);
    let x2 = randn(&mut rng, 32, 9, 1.0);
    let info = Info {
        pi_s: &pi_s,
        estimator: MiEstimator::Mixture,
        x_s: &x2,
    };
    for bonus in [None, Some(&info as &dyn PolicyBonus)] {
        let (mut fast, mut reference) = (
            agent(vec![16], Backend::Fast),
            agent(vec![16], Backend::Reference),
        );
        let want = reference.soft_target_value(&x2, None, bonus);
        close(
            &fast.soft_target_value(&x2, None, bonus),
            &want,
            1e-4,
            "soft value",
        );
    }
}

#[test]
fn every_method_trains_the_same_in_both_backends() {
    let d = Dims {
        state: 6,
        z: 3,
        action: 2,
        skill: Config::default().diayn.skill_dim,
    };
    for method in [
        Method::Sac,
        Method::SacZ,
        Method::Diayn,
        Method::DiaynZ,
        Method::EbeAc,
        Method::EbeAcDiayn,
    ] {
        let mut cfg = Config::default();
        cfg.algo.method = method;
        cfg.network.actor_hidden = vec![32, 32];
        cfg.network.critic_hidden = vec![32, 32];
        let mut learners = [Backend::Fast, Backend::Reference].map(|backend| {
            cfg.algo.backend = backend;
            methods::build(&cfg, d, 11)
        });
        let mut rng = Rng::new(12);
        for step in 0..20 {
            let ts = random_transitions(64, &mut rng);
            let b = Batch::new(&ts, &d, 0.99);
            let [fast, reference] = learners.each_mut().map(|l| l.update(&b));
            for ((name, a), (_, r)) in fast.iter().zip(&reference) {
                assert!(
                    (a - r).abs() <= 1e-3 * r.abs().max(1.0),
                    "{method:?} step {step} {name}: fast {a} vs reference {r}"
                );
            }
        }
        let [fast, reference] = learners.each_ref().map(|l| l.policies());
        for (f, r) in fast.iter().zip(&reference) {
            let err = f
                .weights
                .iter()
                .zip(&r.weights)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(err < 1e-3, "{method:?}: policy weights apart by {err}");
        }
    }
}

#[test]
fn discriminator_gradient_and_pseudo_reward_match_the_reference() {
    let mut cfg = Config::default();
    cfg.network.discriminator_hidden = vec![16, 8];
    // A narrow clamp, so that some log-stds are clamped (no gradient there).
    (cfg.diayn.log_std_min, cfg.diayn.log_std_max) = (-0.05, 0.05);
    let d = Dims {
        state: 6,
        z: 3,
        action: 2,
        skill: cfg.diayn.skill_dim,
    };
    let [mut fast, mut reference] = [Backend::Fast, Backend::Reference].map(|backend| {
        cfg.algo.backend = backend;
        Skills::new(&cfg, d, &mut Rng::new(8))
    });
    let ts = random_transitions(64, &mut Rng::new(9));
    let b = Batch::new(&ts, &d, 0.99);
    close(
        &fast.pseudo_reward(&b),
        &reference.pseudo_reward(&b),
        1e-5,
        "pseudo-reward",
    );
    let ((got, loss), (want, want_loss)) = (fast.gradient(&b), reference.gradient(&b));
    assert!((loss - want_loss).abs() < 1e-5 * want_loss.abs().max(1.0));
    assert!(want.abs().max().double_value(&[]) > 0.0);
    close(&got, &want, 1e-4, "discriminator gradient");
}
