//! The math of the learner's pieces, each checked against an independent reference.

use common::config::{AlgoConfig, Config, NetworkConfig};
use common::{Rng, Transition};
use learning::agent::SacAgent;
use learning::batch::{Batch, Dims};
use learning::methods::diayn::Skills;
use learning::nets::{gaussian_log_prob, tanh_log_det, GaussianPolicy};
use learning::optim::Temperature;
use tch::{Kind, Tensor};

fn values(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(&t.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

#[test]
fn stable_log_one_minus_tanh_squared() {
    let u = Tensor::from_slice(&[-4.0f32, -1.0, 0.0, 0.5, 3.0]).view([5, 1]);
    let stable = values(&tanh_log_det(&u));
    for (x, s) in [-4.0f64, -1.0, 0.0, 0.5, 3.0].iter().zip(&stable) {
        let naive = (1.0 - x.tanh().powi(2)).ln();
        assert!((naive - s).abs() < 1e-5, "u {x}: {naive} vs {s}");
    }
    // Where the naive form is -inf in f32, the stable one stays finite: 2 (ln 2 - |u|).
    let big = Tensor::from_slice(&[30.0f32, -30.0]).view([2, 1]);
    let naive = values(&(big.tanh().square() * -1.0 + 1.0).log());
    assert!(naive.iter().all(|v| v.is_infinite()));
    for v in values(&tanh_log_det(&big)) {
        assert!(
            (v - 2.0 * (std::f64::consts::LN_2 - 30.0)).abs() < 1e-4,
            "{v}"
        );
    }
}

#[test]
fn tanh_gaussian_log_prob_matches_a_numerical_density() {
    // One action dim: p(a) = N(atanh a; mu, s) / (1 - a^2). Its log at the sampled a must
    // equal the policy's log pi, and the density must integrate to 1 over (-1, 1).
    tch::manual_seed(0);
    let policy = GaussianPolicy::new(3, &[8], 1, &mut Rng::new(4));
    let x = Tensor::from_slice(&[0.3f32, -0.2, 0.9]).view([1, 3]);
    let (mean, log_std) = policy.distribution(&x);
    let (mu, sigma) = (values(&mean)[0], values(&log_std)[0].exp());
    let density = |a: f64| {
        let u = a.atanh();
        (-0.5 * ((u - mu) / sigma).powi(2)).exp()
            / (sigma * (2.0 * std::f64::consts::PI).sqrt())
            / (1.0 - a * a)
    };
    for _ in 0..20 {
        let s = policy.sample(&x, &mut Rng::new(9));
        let a = values(&s.action)[0];
        let reference = density(a).ln();
        let ours = values(&s.log_prob)[0];
        assert!(
            (reference - ours).abs() < 1e-3 * (1.0 + reference.abs()),
            "a {a}: {reference} vs {ours}"
        );
    }
    let n = 200_000;
    let integral: f64 = (0..n)
        .map(|i| {
            let a = -1.0 + (i as f64 + 0.5) * 2.0 / n as f64;
            density(a) * 2.0 / n as f64
        })
        .sum();
    assert!((integral - 1.0).abs() < 1e-3, "{integral}");
    // And the Gaussian part alone equals the closed form at u.
    let u = Tensor::from_slice(&[0.7f32]).view([1, 1]);
    let g = values(&gaussian_log_prob(&u, &mean, &log_std))[0];
    let closed =
        -0.5 * ((0.7 - mu) / sigma).powi(2) - sigma.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
    assert!((g - closed).abs() < 1e-5);
}

fn agent(input: usize) -> SacAgent {
    let algo = AlgoConfig::default();
    let w = Temperature::Fixed(0.2);
    SacAgent::new(
        input,
        2,
        &NetworkConfig::default(),
        &algo,
        w,
        &mut Rng::new(1),
    )
}

#[test]
fn td_targets_bootstrap_truncations_not_terminals() {
    let dims = Dims {
        state: 3,
        z: 0,
        action: 2,
        skill: 0,
    };
    let terminal = Transition {
        reward: 1.0,
        terminal: true,
        ..Default::default()
    };
    let truncated = Transition {
        reward: 1.0,
        truncated: true,
        ..Default::default()
    };
    let three_step = Transition {
        reward: 1.0,
        horizon: 3,
        ..Default::default()
    };
    let b = Batch::new(&[terminal, truncated, three_step], &dims, 0.99);
    let a = agent(3);
    let v2 = Tensor::from_slice(&[10.0f32, 10.0, 10.0]).view([3, 1]);
    let y = values(&a.td_target(&b.reward, &b.not_done, &v2));
    assert_eq!(y[0], 1.0, "terminal: no bootstrap");
    assert!(
        (y[1] - (1.0 + 0.99 * 10.0)).abs() < 1e-5,
        "truncated: bootstrap, {}",
        y[1]
    );
    assert!(
        (y[2] - (1.0 + 0.99f64.powi(3) * 10.0)).abs() < 1e-4,
        "a 3-step transition bootstraps with gamma^3, {}",
        y[2]
    );
    // The soft value itself is checked against the networks in tests/gradients.rs.
}

#[test]
fn polyak_moves_targets_by_tau() {
    let mut a = agent(3);
    let before = values(&a.target.params);
    // Change the online critic, then average.
    tch::no_grad(|| {
        let _ = a.critic.params.shallow_clone().g_add_scalar_(1.0);
    });
    let online = values(&a.critic.params.detach());
    a.update_target();
    let after = values(&a.target.params);
    for i in 0..before.len() {
        let want = 0.995 * before[i] + 0.005 * online[i];
        assert!((after[i] - want).abs() < 1e-6);
    }
}

#[test]
fn sac_step_fits_the_critic() {
    // Repeated steps on one fixed batch drive the critic loss down.
    let dims = Dims {
        state: 3,
        z: 0,
        action: 2,
        skill: 0,
    };
    let mut rng = Rng::new(2);
    let ts: Vec<Transition> = (0..64)
        .map(|_| {
            let mut t = Transition::default();
            for v in t.state[..3].iter_mut().chain(&mut t.next_state[..3]) {
                *v = rng.range(-1.0, 1.0) as f32;
            }
            t.action[0] = rng.range(-1.0, 1.0) as f32;
            t.reward = t.state[0];
            t.terminal = true;
            t
        })
        .collect();
    let b = Batch::new(&ts, &dims, 0.99);
    let mut a = agent(3);
    let first = a
        .step(&b.s, &b.a, &b.reward, &b.not_done, &b.s2)
        .critic_loss;
    let mut last = first;
    for _ in 0..300 {
        last = a
            .step(&b.s, &b.a, &b.reward, &b.not_done, &b.s2)
            .critic_loss;
    }
    assert!(last < 0.1 * first, "critic loss {first} -> {last}");
}

#[test]
fn diayn_pseudo_reward_uses_the_current_discriminator_and_is_clipped() {
    let mut cfg = Config::default();
    cfg.diayn.skill_dim = 2;
    let dims = Dims {
        state: 3,
        z: 0,
        action: 2,
        skill: 2,
    };
    let mut skills = Skills::new(&cfg, dims, &mut Rng::new(3));
    let mut rng = Rng::new(5);
    let ts: Vec<Transition> = (0..128)
        .map(|i| {
            let mut t = Transition::default();
            // The skill is readable from s': the discriminator can learn it.
            let k = if i % 2 == 0 { 1.0 } else { -1.0 };
            t.skill[..2].copy_from_slice(&[k, -k]);
            t.next_state[..3].copy_from_slice(&[k, rng.range(-0.1, 0.1) as f32, 0.0]);
            t
        })
        .collect();
    let b = Batch::new(&ts, &dims, 0.99);
    let r0 = values(&skills.pseudo_reward(&b)).iter().sum::<f64>();
    for _ in 0..300 {
        skills.update(&b);
    }
    let r1 = values(&skills.pseudo_reward(&b)).iter().sum::<f64>();
    assert!(
        r1 > r0 + 1.0,
        "a better discriminator pays more: {r0} -> {r1}"
    );
    assert!(
        values(&skills.pseudo_reward(&b))
            .iter()
            .all(|&r| r.abs() <= 4.0 + 1e-6),
        "clipped to 2L = 4"
    );
    // A far-off skill (log p(k) very low) hits the clip exactly.
    let mut far = ts[0];
    far.skill[..2].copy_from_slice(&[40.0, 40.0]);
    far.next_state[0] = 40.0;
    let r = values(&skills.pseudo_reward(&Batch::new(&[far], &dims, 0.99)))[0];
    assert!(r.abs() == 4.0, "{r}");
    // The reward the critics see: r + lambda_D r_D.
    let r_d = skills.pseudo_reward(&b);
    let total = values(&skills.reward(&b, &r_d));
    let parts = values(&r_d);
    assert!((total[0] - 0.1 * parts[0]).abs() < 1e-6);
}
