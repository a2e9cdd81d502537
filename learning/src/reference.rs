//! The readable reference of every loss, on libtorch's autograd: each function is its
//! equation, written with tensor ops on the plain networks of [`crate::nets`]. With
//! `algo.backend = "reference"` the learner trains by differentiating these; the default
//! fast passes ([`crate::agent`] on [`crate::manual`], and
//! [`crate::methods::ebe_ac::information`]) compute the same values and gradients by hand,
//! and `tests/gradients.rs` holds them to these functions. To change a loss, change it
//! here, train with the reference backend, then bring the fast pass along.
//!
//! DIAYN's discriminator and pseudo-reward are written on autograd in `methods::diayn`
//! beside their hand-written pass (the reference backend uses the first).

use crate::nets::{gaussian_log_prob, GaussianPolicy, PolicySample, TwinCritic};
use common::config::MiEstimator;
use tch::{Kind, Tensor};

/// The critics regress to the TD target y (SAC, eq. 5 of Haarnoja et al. 2018, both twins):
///   L_Q = sum_j mean_b (Q_j(x, a) - y)^2
pub fn critic_loss(critic: &TwinCritic, x: &Tensor, a: &Tensor, y: &Tensor) -> Tensor {
    let q = critic.forward(&Tensor::cat(&[x, a], 1)); // [2, B]
    (q - y.view([1, -1]))
        .square()
        .mean_dim(1, false, Kind::Float)
        .sum(Kind::Float)
}

/// The soft value of the next inputs under the target critics, at a' ~ pi(.|x'):
///   v(x') = min_j Qbar_j(x', a') - w log pi(a'|x') + bonus(a')
/// (`bonus`: EBE-AC's beta i(s', a') for Q_z; none for plain SAC). No gradient.
pub fn soft_value(
    target: &TwinCritic,
    x2: &Tensor,
    next: &PolicySample,
    w: f64,
    bonus: Option<&Tensor>,
) -> Tensor {
    let q = TwinCritic::min(&target.forward(&Tensor::cat(&[x2, &next.action], 1)));
    let v = q - &next.log_prob * w;
    match bonus {
        Some(b) => (v + b).detach(),
        None => v.detach(),
    }
}

/// The policy maximizes the soft Q value at its reparameterized sample a~ (critics held
/// fixed), plus a method's own term:
///   L_pi = mean_b (w log pi(a~|x) - bonus(a~) - min_j Q_j(x, a~))
pub fn policy_loss(
    critic: &TwinCritic,
    x: &Tensor,
    s: &PolicySample,
    w: f64,
    bonus: Option<&Tensor>,
) -> Tensor {
    let q = TwinCritic::min(
        &critic.forward_with(&critic.params.detach(), &Tensor::cat(&[x, &s.action], 1)),
    );
    let mut objective = &s.log_prob * w - q;
    if let Some(b) = bonus {
        objective -= b;
    }
    objective.mean(Kind::Float)
}

/// EBE-AC's information bonus at pi_z's pre-squash samples u (log N_z(u) = `log_n_z`),
/// with pi_s at its inputs `x_s` and its parameters held fixed, shape [B, 1]:
///   mixture: i = log N_z(u) - log((1 - eps) N_s(u) + eps N_z(u))   (<= -log eps)
///   kl:      i = log N_z(u) - log N_s(u)
/// (the tanh corrections of both densities are the same function of u and cancel).
pub fn information(
    pi_s: &GaussianPolicy,
    estimator: MiEstimator,
    eps: f64,
    x_s: &Tensor,
    u: &Tensor,
    log_n_z: &Tensor,
) -> Tensor {
    let (mean, log_std) = pi_s.distribution_with(&pi_s.net.params.detach(), x_s);
    let log_n_s = gaussian_log_prob(u, &mean, &log_std);
    match estimator {
        MiEstimator::Kl => log_n_z - log_n_s,
        MiEstimator::Mixture => {
            let mixture = Tensor::cat(&[&log_n_s + (1.0 - eps).ln(), log_n_z + eps.ln()], 1)
                .logsumexp(1, true);
            log_n_z - mixture
        }
    }
}

/// The gradient of `loss` in `params`.
pub fn gradient(loss: &Tensor, params: &Tensor) -> Tensor {
    Tensor::run_backward(&[loss], &[params], false, false)
        .pop()
        .expect("one gradient")
}
