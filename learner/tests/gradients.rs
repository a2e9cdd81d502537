//! The hand-written passes of the SAC pieces against libtorch's autograd on the plain
//! (readable) networks: same losses, same gradients.

use common::config::{AlgoConfig, NetworkConfig};
use common::Rng;
use learner::agent::SacAgent;
use learner::methods::ebe_ac::information;
use learner::nets::{gaussian_log_prob, TwinCritic};
use learner::optim::Temperature;
use tch::{Kind, Tensor};

fn randn(rng: &mut Rng, rows: i64, cols: i64, scale: f64) -> Tensor {
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| (scale * rng.normal()) as f32)
        .collect();
    Tensor::from_slice(&v).view([rows, cols])
}

/// The mixture information bonus written with tensor ops, for autograd.
fn information_reference(
    plain: &SacAgent,
    eps: f64,
    x_s: &Tensor,
    u: &Tensor,
    log_n_z: &Tensor,
) -> Tensor {
    let (mean, log_std) = plain
        .policy
        .distribution_with(&plain.policy.net.params.detach(), x_s);
    let log_n_s = gaussian_log_prob(u, &mean, &log_std);
    let mixture =
        Tensor::cat(&[&log_n_s + (1.0 - eps).ln(), log_n_z + eps.ln()], 1).logsumexp(1, true);
    log_n_z - mixture
}

fn close(a: &Tensor, b: &Tensor, what: &str) {
    let err = (a - b).abs().max().double_value(&[]);
    let scale = b.abs().max().double_value(&[]).max(1e-3);
    assert!(
        err <= 1e-4 * scale,
        "{what}: max error {err} (scale {scale})"
    );
}

fn agent(hidden: Vec<usize>) -> SacAgent {
    let net = NetworkConfig {
        actor_hidden: vec![32, 24],
        critic_hidden: hidden,
        discriminator_hidden: vec![16],
    };
    SacAgent::new(
        9,
        3,
        &net,
        &AlgoConfig::default(),
        Temperature::Fixed(0.3),
        &mut Rng::new(2),
    )
}

#[test]
fn critic_gradient_matches_autograd() {
    for hidden in [vec![16], vec![16, 8]] {
        let mut a = agent(hidden);
        let mut rng = Rng::new(4);
        let (x, act, y) = (
            randn(&mut rng, 64, 9, 1.0),
            randn(&mut rng, 64, 3, 0.5),
            randn(&mut rng, 64, 1, 2.0),
        );
        let (grad, loss, _) = a.critic_gradient(&x, &act, &y);
        let q = a.critic.forward(&Tensor::cat(&[&x, &act], 1));
        let reference = (&q - y.view([1, -1]))
            .square()
            .mean_dim(1, false, Kind::Float)
            .sum(Kind::Float);
        let auto = Tensor::run_backward(&[&reference], &[&a.critic.params], false, false);
        assert!((loss - reference.double_value(&[])).abs() < 1e-4 * loss.abs().max(1.0));
        close(&grad, &auto[0], "critic gradient");
    }
}

#[test]
fn policy_gradient_matches_autograd_with_and_without_a_bonus() {
    let mut a = agent(vec![16]);
    let plain = agent(vec![16]);
    let mut rng = Rng::new(5);
    let x = randn(&mut rng, 128, 9, 1.0);
    for with_bonus in [false, true] {
        // The autograd reference: the same noise, the same objective.
        let mut noise = a.noise.clone();
        let s = a.policy.sample(&x, &mut noise);
        let q = TwinCritic::min(
            &a.critic
                .forward_with(&a.critic.params.detach(), &Tensor::cat(&[&x, &s.action], 1)),
        );
        let mut objective = &s.log_prob * 0.3 - q;
        let x_s = x.shallow_clone(); // pi_s of the same input size here
        if with_bonus {
            objective -= information_reference(&plain, 0.1, &x_s, &s.u, &s.gaussian_log_prob);
        }
        let reference = objective.mean(Kind::Float);
        let auto = Tensor::run_backward(&[&reference], &[&a.policy.net.params], false, false);

        let mixture = common::config::MiEstimator::Mixture;
        let (grad, loss, _) = a.policy_gradient(&x, |sample| {
            with_bonus.then(|| information(&plain, mixture, 0.1, &x_s, sample))
        });
        assert!(
            (loss - reference.double_value(&[])).abs() < 1e-4 * loss.abs().max(1.0),
            "loss {loss} vs {}",
            reference.double_value(&[])
        );
        close(
            &grad,
            &auto[0],
            if with_bonus {
                "policy gradient with bonus"
            } else {
                "policy gradient"
            },
        );
    }
}

#[test]
fn soft_target_value_matches_the_networks() {
    let mut a = agent(vec![16]);
    let mut rng = Rng::new(6);
    let x2 = randn(&mut rng, 32, 9, 1.0);
    let mut noise = a.noise.clone();
    let s = a.policy.sample(&x2, &mut noise);
    let q = TwinCritic::min(&a.target.forward(&Tensor::cat(&[&x2, &s.action], 1)));
    let want = (q - &s.log_prob * 0.3).detach();
    let v = a.soft_target_value(&x2, |_| None);
    close(&v, &want, "soft value");
}
