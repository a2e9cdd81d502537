//! The acting policy in plain Rust: the MLP that the learner trains in libtorch, evaluated
//! on a flat f32 weight array, so that actors never link libtorch.
//!
//! Weight layout (version 1): with observation normalization (`algo.normalize_observations`)
//! first the input's mean `[in]` and inverse standard deviation `[in]` (the input becomes
//! `clamp((x - mean) * inv_std, -NORM_CLIP, NORM_CLIP)`); then for each linear layer in
//! order, its weight as `[out][in]` row-major (PyTorch's `nn.Linear` layout), then its
//! bias `[out]`. ReLU after every layer but the last. The last layer depends on the
//! [`Head`]: a squashed Gaussian (SAC) has `2 * action` outputs, the mean (first `action`)
//! and the log-std (next `action`, clamped to [`LOG_STD_MIN`, `LOG_STD_MAX`]), and acts
//! `tanh(mean + exp(log_std) * eps)`; a deterministic head (TD3) has `action` outputs and
//! acts `clamp(tanh(out) + noise * eps, -1, 1)`; both act `tanh(mean)` when acting
//! deterministically. [`PolicyLayout::hash`] identifies the layout so that weights are
//! never applied to a network of another shape.

use crate::Rng;

/// Clamp of the policy's log-std (SAC v2's usual [-20, 2]).
pub const LOG_STD_MIN: f32 = -20.0;
pub const LOG_STD_MAX: f32 = 2.0;
/// Normalized inputs are clipped to +- this many standard deviations (SB3's VecNormalize).
pub const NORM_CLIP: f32 = 10.0;

/// What a policy network outputs and how an action is drawn from it in training.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Head {
    /// Mean and log-std: `tanh(mean + exp(log_std) * eps)`, eps ~ N(0, 1) (SAC).
    SquashedGaussian,
    /// The action before its tanh: `clamp(tanh(out) + noise * eps, -1, 1)` (TD3's
    /// exploration noise, in action units).
    Deterministic { noise: f32 },
}

impl Head {
    /// The network's outputs for an action of `action` dimensions.
    pub fn outputs(self, action: usize) -> usize {
        match self {
            Head::SquashedGaussian => 2 * action,
            Head::Deterministic { .. } => action,
        }
    }
}

/// What a policy sees, concatenated in this order: the state s, then the heuristic z
/// (if `z`), then the DIAYN skill k (if `skill`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Inputs {
    pub z: bool,
    pub skill: bool,
}

impl Inputs {
    pub fn size(&self, state: usize, z: usize, skill: usize) -> usize {
        state + if self.z { z } else { 0 } + if self.skill { skill } else { 0 }
    }

    /// Writes (s[, z][, k]) into `out` (cleared first).
    pub fn build(&self, s: &[f32], z: &[f32], k: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(s);
        if self.z {
            out.extend_from_slice(z);
        }
        if self.skill {
            out.extend_from_slice(k);
        }
    }
}

/// The names of the acting policies' flat weights (as the learner broadcasts them,
/// deployed policy first) in a learner checkpoint.
pub const CHECKPOINT_POLICIES: [&str; 2] = ["export.policy0", "export.policy1"];

/// One acting policy as the learner exports and broadcasts it and actors run it: its
/// layout and its flat weights.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyWeights {
    pub layout: PolicyLayout,
    pub weights: Vec<f32>,
}

/// The shape of a policy network.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyLayout {
    pub input: usize,
    pub hidden: Vec<usize>,
    pub action: usize,
    /// The weights start with the input's normalization (mean, inverse std).
    pub normalized: bool,
    pub head: Head,
}

impl PolicyLayout {
    /// Layer widths from input to output (`head.outputs(action)` outputs).
    pub fn sizes(&self) -> Vec<usize> {
        let mut v = Vec::with_capacity(self.hidden.len() + 2);
        v.push(self.input);
        v.extend_from_slice(&self.hidden);
        v.push(self.head.outputs(self.action));
        v
    }

    /// Number of f32 in the flat weight array.
    pub fn param_count(&self) -> usize {
        self.normalizer_len()
            + self
                .sizes()
                .windows(2)
                .map(|w| w[0] * w[1] + w[1])
                .sum::<usize>()
    }

    /// Number of f32 of the input normalization at the start of the weights.
    pub fn normalizer_len(&self) -> usize {
        if self.normalized {
            2 * self.input
        } else {
            0
        }
    }

    /// FNV-1a of the layout version and the sizes.
    pub fn hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: u64| {
            for b in x.to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(1); // layout version
        if self.normalized {
            eat(u64::MAX);
        }
        if let Head::Deterministic { noise } = self.head {
            eat(u64::MAX - 1);
            eat(noise.to_bits() as u64);
        }
        for s in self.sizes() {
            eat(s as u64);
        }
        h
    }
}

/// Weights of the wrong size for a layout.
#[derive(Debug, thiserror::Error)]
#[error("policy weights: expected {expected} f32 for layout {layout:?}, got {got}")]
pub struct WrongSize {
    pub layout: PolicyLayout,
    pub expected: usize,
    pub got: usize,
}

/// A policy ready to act: layout, weights and scratch buffers.
#[derive(Clone, Debug)]
pub struct Policy {
    layout: PolicyLayout,
    weights: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl Policy {
    pub fn new(layout: PolicyLayout, weights: Vec<f32>) -> Result<Self, WrongSize> {
        let expected = layout.param_count();
        if weights.len() != expected {
            return Err(WrongSize {
                layout,
                expected,
                got: weights.len(),
            });
        }
        let widest = layout.sizes().into_iter().max().unwrap_or(0);
        Ok(Self {
            layout,
            weights,
            a: vec![0.0; widest],
            b: vec![0.0; widest],
        })
    }

    pub fn layout(&self) -> &PolicyLayout {
        &self.layout
    }

    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// The network's raw outputs for `input`: the mean, then the (clamped) log-std of a
    /// squashed Gaussian (empty for a deterministic head).
    pub fn forward(&mut self, input: &[f32]) -> (&[f32], &[f32]) {
        assert_eq!(input.len(), self.layout.input, "policy input size");
        let sizes = self.layout.sizes();
        let layers = sizes.len() - 1;
        let n = input.len();
        let mut off = self.layout.normalizer_len();
        if self.layout.normalized {
            let (mean, inv_std) = self.weights[..2 * n].split_at(n);
            for j in 0..n {
                self.a[j] = ((input[j] - mean[j]) * inv_std[j]).clamp(-NORM_CLIP, NORM_CLIP);
            }
        } else {
            self.a[..n].copy_from_slice(input);
        }
        for l in 0..layers {
            let (n_in, n_out) = (sizes[l], sizes[l + 1]);
            let w = &self.weights[off..off + n_in * n_out];
            let bias = &self.weights[off + n_in * n_out..off + n_in * n_out + n_out];
            off += n_in * n_out + n_out;
            let x = &self.a[..n_in];
            for (o, out) in self.b[..n_out].iter_mut().enumerate() {
                let row = &w[o * n_in..(o + 1) * n_in];
                let mut acc = bias[o];
                for (wi, xi) in row.iter().zip(x) {
                    acc += wi * xi;
                }
                *out = if l + 1 < layers { acc.max(0.0) } else { acc };
            }
            std::mem::swap(&mut self.a, &mut self.b);
        }
        let act = self.layout.action;
        let outputs = self.layout.head.outputs(act);
        for v in &mut self.a[act..outputs] {
            *v = v.clamp(LOG_STD_MIN, LOG_STD_MAX);
        }
        (&self.a[..act], &self.a[act..outputs])
    }

    /// Writes the action for `input` into `out`: drawn with `noise` as the head says, or
    /// the deterministic `tanh(mean)` when `noise` is `None`.
    pub fn act(&mut self, input: &[f32], noise: Option<&mut Rng>, out: &mut [f32]) {
        let act = self.layout.action;
        let head = self.layout.head;
        let (mean, log_std) = self.forward(input);
        match (noise, head) {
            (Some(rng), Head::SquashedGaussian) => {
                for i in 0..act {
                    let eps = rng.normal() as f32;
                    out[i] = (mean[i] + log_std[i].exp() * eps).tanh();
                }
            }
            (Some(rng), Head::Deterministic { noise }) => {
                for i in 0..act {
                    let eps = rng.normal() as f32;
                    out[i] = (mean[i].tanh() + noise * eps).clamp(-1.0, 1.0);
                }
            }
            (None, _) => {
                for i in 0..act {
                    out[i] = mean[i].tanh();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_forward() {
        // 2 -> 2 -> 2 (action 1): W1 = I, b1 = (0, -5); W2 = [[1, 1], [0, 0]], b2 = (0, 9).
        let layout = PolicyLayout {
            input: 2,
            hidden: vec![2],
            action: 1,
            normalized: false,
            head: Head::SquashedGaussian,
        };
        assert_eq!(layout.param_count(), 12);
        let w = vec![1.0, 0.0, 0.0, 1.0, 0.0, -5.0, 1.0, 1.0, 0.0, 0.0, 0.0, 9.0];
        let mut p = Policy::new(layout.clone(), w).unwrap();
        let (mean, log_std) = p.forward(&[2.0, 3.0]);
        assert_eq!(mean, &[2.0]); // relu(2) + relu(3 - 5)
        assert_eq!(log_std, &[LOG_STD_MAX]); // 9 clamped
        let mut a = [0.0];
        p.act(&[2.0, 3.0], None, &mut a);
        assert_eq!(a[0], 2.0f32.tanh());
        p.act(&[2.0, 3.0], Some(&mut Rng::new(1)), &mut a);
        assert!(a[0] > -1.0 && a[0] < 1.0);
        assert!(Policy::new(layout.clone(), vec![0.0; 3]).is_err());
        let other = PolicyLayout {
            input: 3,
            ..layout.clone()
        };
        assert_ne!(layout.hash(), other.hash());
        // Normalized: mean (1, 1), inverse std (1, 0.5), then the same layers: the input
        // (3, 7) becomes (2, 3).
        let normalized = PolicyLayout {
            normalized: true,
            ..layout.clone()
        };
        assert_ne!(layout.hash(), normalized.hash());
        let mut nw = vec![1.0, 1.0, 1.0, 0.5];
        nw.extend([1.0, 0.0, 0.0, 1.0, 0.0, -5.0, 1.0, 1.0, 0.0, 0.0, 0.0, 9.0]);
        let mut p = Policy::new(normalized, nw).unwrap();
        assert_eq!(p.forward(&[3.0, 7.0]).0, &[2.0]);
        assert_eq!(p.forward(&[1e6, 1.0]).0, &[NORM_CLIP], "clipped");
    }

    #[test]
    fn a_deterministic_head_acts_its_tanh_plus_clamped_noise() {
        // 1 -> 1 (action 1, no hidden layer): out = 2 x.
        let layout = PolicyLayout {
            input: 1,
            hidden: vec![],
            action: 1,
            normalized: false,
            head: Head::Deterministic { noise: 0.1 },
        };
        assert_eq!(layout.sizes(), vec![1, 1]);
        let gaussian = PolicyLayout {
            head: Head::SquashedGaussian,
            ..layout.clone()
        };
        assert_ne!(layout.hash(), gaussian.hash());
        let mut p = Policy::new(layout, vec![2.0, 0.0]).unwrap();
        let (mean, log_std) = p.forward(&[0.5]);
        assert_eq!((mean, log_std.len()), (&[1.0f32][..], 0));
        let mut a = [0.0];
        p.act(&[0.5], None, &mut a);
        assert_eq!(a[0], 1.0f32.tanh());
        let mut rng = Rng::new(3);
        let draws: Vec<f32> = (0..2000)
            .map(|_| {
                p.act(&[0.5], Some(&mut rng), &mut a);
                a[0]
            })
            .collect();
        let mean = draws.iter().sum::<f32>() / draws.len() as f32;
        let sd =
            (draws.iter().map(|d| (d - mean).powi(2)).sum::<f32>() / draws.len() as f32).sqrt();
        assert!(
            (mean - 1.0f32.tanh()).abs() < 0.01 && (sd - 0.1).abs() < 0.01,
            "{mean} {sd}"
        );
        p.act(&[100.0], Some(&mut rng), &mut a);
        assert!(a[0] <= 1.0, "clamped");
    }
}
