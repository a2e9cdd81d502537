//! The networks, each on one flat parameter tensor (one Adam state and one Polyak `lerp_`
//! per network instead of one per layer): the MLP, the tanh-Gaussian policy, the twin
//! critic as one batched network, and the Gaussian skill discriminator.

use common::policy::{Head, PolicyLayout, LOG_STD_MAX, LOG_STD_MIN};
use common::Rng;
use tch::{Kind, Tensor};

/// ln(2 pi) / 2.
pub const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;

/// log N(x; mu, sigma) of one coordinate from z = (x - mu) / sigma and log sigma:
///   -z^2 / 2 - log sigma - ln(2 pi) / 2
/// The scalar form for the fast passes; [`standardized_log_prob`] is the tensor form.
pub fn gaussian_log_density(z: f32, log_std: f32) -> f32 {
    -0.5 * z * z - log_std - HALF_LOG_2PI as f32
}

/// [`gaussian_log_density`] over tensors of z and log sigma, summed over the last
/// dimension, shape [B, 1].
pub fn standardized_log_prob(z: &Tensor, log_std: &Tensor) -> Tensor {
    (z.square() * -0.5 - log_std - HALF_LOG_2PI).sum_dim_intlist(-1, true, Kind::Float)
}

/// Uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)) for every weight and bias: PyTorch's
/// `nn.Linear` default, drawn from our own seeded stream.
fn init_layer(rng: &mut Rng, n_in: usize, n_out: usize, out: &mut Vec<f32>) {
    let bound = 1.0 / (n_in as f64).sqrt();
    out.extend((0..n_in * n_out + n_out).map(|_| rng.range(-bound, bound) as f32));
}

fn leaf(values: &[f32]) -> Tensor {
    Tensor::from_slice(values).set_requires_grad(true)
}

/// An MLP `sizes[0] -> ... -> sizes[n]`, ReLU between layers, on a flat parameter tensor in
/// the layout of `common::policy` (per layer: weight `[out, in]` row-major, then bias).
pub struct Mlp {
    pub params: Tensor,
    sizes: Vec<i64>,
}

impl Mlp {
    pub fn new(sizes: &[usize], rng: &mut Rng) -> Self {
        let mut v = Vec::new();
        for w in sizes.windows(2) {
            init_layer(rng, w[0], w[1], &mut v);
        }
        Self {
            params: leaf(&v),
            sizes: sizes.iter().map(|&s| s as i64).collect(),
        }
    }

    pub fn sizes(&self) -> &[i64] {
        &self.sizes
    }

    /// The forward pass with `params` (the live ones, or a detached view of them).
    pub fn forward_with(&self, params: &Tensor, x: &Tensor) -> Tensor {
        let layers = self.sizes.len() - 1;
        let mut off = 0;
        let mut h = x.shallow_clone();
        for l in 0..layers {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let w = params.narrow(0, off, n_in * n_out).view([n_out, n_in]);
            let b = params.narrow(0, off + n_in * n_out, n_out);
            off += n_in * n_out + n_out;
            h = h.linear(&w, Some(&b));
            if l + 1 < layers {
                h = h.relu();
            }
        }
        h
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_with(&self.params, x)
    }
}

/// A draw from the tanh-squashed Gaussian policy, reparameterized.
pub struct PolicySample {
    /// tanh(u), in (-1, 1).
    pub action: Tensor,
    /// The pre-squash Gaussian sample u = mean + std * eps.
    pub u: Tensor,
    /// log pi(a|x) = log N(u; mean, std) - sum log(1 - tanh(u)^2), shape [B, 1].
    pub log_prob: Tensor,
    /// log N(u; mean, std) alone, shape [B, 1].
    pub gaussian_log_prob: Tensor,
}

/// A tensor of standard normal draws from `rng` (the draws of
/// [`crate::elementwise::standard_normals`], as the fast passes take them).
pub fn standard_normal(rng: &mut Rng, shape: &[i64]) -> Tensor {
    let n: i64 = shape.iter().product();
    let v = crate::elementwise::standard_normals(rng, n as usize);
    Tensor::from_slice(&v).view(shape)
}

/// log N(u; mean, exp(log_std)) summed over the action dims, shape [B, 1].
pub fn gaussian_log_prob(u: &Tensor, mean: &Tensor, log_std: &Tensor) -> Tensor {
    standardized_log_prob(&((u - mean) * (-log_std).exp()), log_std)
}

/// sum log(1 - tanh(u)^2) in the stable form 2 (ln 2 - u - softplus(-2u)), shape [B, 1].
pub fn tanh_log_det(u: &Tensor) -> Tensor {
    ((-u - (u * -2.0).softplus() + std::f64::consts::LN_2) * 2.0).sum_dim_intlist(
        -1,
        true,
        Kind::Float,
    )
}

/// The actor: an MLP whose last layer gives the mean and log-std of a Gaussian over
/// pre-squash actions (appendix B.1.1); actions are tanh of a sample.
pub struct GaussianPolicy {
    pub net: Mlp,
    action_dim: i64,
}

impl GaussianPolicy {
    pub fn new(input: usize, hidden: &[usize], action_dim: usize, rng: &mut Rng) -> Self {
        let layout = PolicyLayout {
            input,
            hidden: hidden.to_vec(),
            action: action_dim,
            normalized: false,
            head: Head::SquashedGaussian,
        };
        Self {
            net: Mlp::new(&layout.sizes(), rng),
            action_dim: action_dim as i64,
        }
    }

    /// The layout of the flat weights, as the pure-Rust actors read them.
    pub fn layout(&self) -> PolicyLayout {
        let s = self.net.sizes();
        PolicyLayout {
            input: s[0] as usize,
            hidden: s[1..s.len() - 1].iter().map(|&h| h as usize).collect(),
            action: self.action_dim as usize,
            normalized: false,
            head: Head::SquashedGaussian,
        }
    }

    /// Mean and clamped log-std for inputs `x`.
    pub fn distribution(&self, x: &Tensor) -> (Tensor, Tensor) {
        self.distribution_with(&self.net.params, x)
    }

    /// [`Self::distribution`] with given parameters (e.g. detached ones).
    pub fn distribution_with(&self, params: &Tensor, x: &Tensor) -> (Tensor, Tensor) {
        let out = self.net.forward_with(params, x);
        let mean = out.narrow(1, 0, self.action_dim);
        let log_std = out
            .narrow(1, self.action_dim, self.action_dim)
            .clamp(LOG_STD_MIN as f64, LOG_STD_MAX as f64);
        (mean, log_std)
    }

    /// A reparameterized sample for each row of `x`, with standard normal noise from
    /// `noise`, through autograd: the readable reference that `tests/gradients.rs` checks
    /// the hand-written passes of [`crate::agent`] against (training uses those).
    pub fn sample(&self, x: &Tensor, noise: &mut Rng) -> PolicySample {
        let (mean, log_std) = self.distribution(x);
        let eps = standard_normal(noise, &mean.size());
        let u = &mean + log_std.exp() * &eps;
        // log N(u; mean, std) with (u - mean) / std = eps exactly.
        let gaussian_log_prob = standardized_log_prob(&eps, &log_std);
        let log_prob = &gaussian_log_prob - tanh_log_det(&u);
        PolicySample {
            action: u.tanh(),
            u,
            log_prob,
            gaussian_log_prob,
        }
    }
}

/// Twin Q-networks (appendix B.1.2) as one batched MLP: per layer a weight `[2, out, in]`
/// and a bias `[2, out]` in one flat tensor, so both critics run in the same matmuls.
pub struct TwinCritic {
    pub params: Tensor,
    sizes: Vec<i64>,
}

impl TwinCritic {
    /// `input` is the size of (x, a); `hidden` the widths of each critic.
    pub fn new(input: usize, hidden: &[usize], rng: &mut Rng) -> Self {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(1);
        let mut v = Vec::new();
        for w in sizes.windows(2) {
            // Both critics' weights, then both biases: the [2, out, in] / [2, out] layout.
            let (mut a, mut b) = (Vec::new(), Vec::new());
            init_layer(rng, w[0], w[1], &mut a);
            init_layer(rng, w[0], w[1], &mut b);
            let nw = w[0] * w[1];
            v.extend_from_slice(&a[..nw]);
            v.extend_from_slice(&b[..nw]);
            v.extend_from_slice(&a[nw..]);
            v.extend_from_slice(&b[nw..]);
        }
        Self {
            params: leaf(&v),
            sizes: sizes.iter().map(|&s| s as i64).collect(),
        }
    }

    /// Layer widths from (x, a) to the single output.
    pub fn sizes(&self) -> &[i64] {
        &self.sizes
    }

    /// A copy with the same parameters (a target network), outside autograd.
    pub fn clone_detached(&self) -> Self {
        Self {
            params: self.params.detach().copy(),
            sizes: self.sizes.clone(),
        }
    }

    /// Both critics' values for inputs `xa` = (x, a): shape [2, B].
    pub fn forward_with(&self, params: &Tensor, xa: &Tensor) -> Tensor {
        let layers = self.sizes.len() - 1;
        let mut off = 0;
        let mut h = xa.unsqueeze(0);
        for l in 0..layers {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let w = params
                .narrow(0, off, 2 * n_in * n_out)
                .view([2, n_out, n_in]);
            let b = params
                .narrow(0, off + 2 * n_in * n_out, 2 * n_out)
                .view([2, 1, n_out]);
            off += 2 * (n_in * n_out + n_out);
            h = h.matmul(&w.transpose(1, 2)) + b;
            if l + 1 < layers {
                h = h.relu();
            }
        }
        h.squeeze_dim(-1)
    }

    pub fn forward(&self, xa: &Tensor) -> Tensor {
        self.forward_with(&self.params, xa)
    }

    /// min_j Q_j, shape [B, 1].
    pub fn min(q: &Tensor) -> Tensor {
        q.amin(0, false).unsqueeze(-1)
    }
}

/// DIAYN's discriminator q(k | s): an MLP with a mean and a log-std head over skills.
pub struct Discriminator {
    pub net: Mlp,
    skill_dim: i64,
    log_std_range: (f64, f64),
}

impl Discriminator {
    pub fn new(
        input: usize,
        hidden: &[usize],
        skill_dim: usize,
        log_std_range: (f64, f64),
        rng: &mut Rng,
    ) -> Self {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(2 * skill_dim);
        Self {
            net: Mlp::new(&sizes, rng),
            skill_dim: skill_dim as i64,
            log_std_range,
        }
    }

    /// log q(k | s), shape [B, 1].
    pub fn log_prob(&self, s: &Tensor, k: &Tensor) -> Tensor {
        let out = self.net.forward(s);
        let mean = out.narrow(1, 0, self.skill_dim);
        let log_std = out
            .narrow(1, self.skill_dim, self.skill_dim)
            .clamp(self.log_std_range.0, self.log_std_range.1);
        gaussian_log_prob(k, &mean, &log_std)
    }
}

/// log p(k) for the skill prior N(0, I), shape [B, 1].
pub fn standard_normal_log_prob(k: &Tensor) -> Tensor {
    standardized_log_prob(k, &k.zeros_like())
}
