//! A sampled batch of transitions as tensors.

use common::{Rng, Transition};
use tch::Tensor;

/// `n` transitions of random content, for benchmarks and tests: every array filled with
/// standard normals, actions uniform in (-0.9, 0.9) (inside tanh's range, so their
/// log-densities are finite), rewards standard normal.
pub fn random_transitions(n: usize, rng: &mut Rng) -> Vec<Transition> {
    (0..n)
        .map(|_| {
            let mut t = Transition::default();
            for v in t
                .state
                .iter_mut()
                .chain(&mut t.next_state)
                .chain(&mut t.z)
                .chain(&mut t.next_z)
                .chain(&mut t.skill)
            {
                *v = rng.normal() as f32;
            }
            for v in &mut t.action {
                *v = rng.range(-0.9, 0.9) as f32;
            }
            t.reward = rng.normal() as f32;
            t
        })
        .collect()
}

/// The sizes of a task's vectors (the used prefix of each `Transition` array).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    pub state: usize,
    pub z: usize,
    pub action: usize,
    /// DIAYN's skill dimension L (0 when the method has no skills).
    pub skill: usize,
}

/// Row-major `[B, dim]` tensors of a batch; `reward` and `not_done` are `[B, 1]`.
pub struct Batch {
    pub s: Tensor,
    pub s2: Tensor,
    pub a: Tensor,
    pub reward: Tensor,
    /// 0 for terminal transitions (success, failure), else gamma^(horizon - 1) (1 for a
    /// plain transition; time-outs bootstrap), so that the TD target
    /// `r + gamma * not_done * V(s')` discounts an n-step transition's s' by gamma^n.
    pub not_done: Tensor,
    pub z: Tensor,
    pub z2: Tensor,
    pub k: Tensor,
}

fn gather(ts: &[Transition], dim: usize, field: impl Fn(&Transition) -> &[f32]) -> Tensor {
    let mut v = Vec::with_capacity(ts.len() * dim);
    for t in ts {
        v.extend_from_slice(&field(t)[..dim]);
    }
    Tensor::from_slice(&v).view([ts.len() as i64, dim as i64])
}

impl Batch {
    /// The batch of `ts` (of sizes `d`; `gamma` discounts n-step transitions' bootstraps).
    pub fn new(ts: &[Transition], d: &Dims, gamma: f64) -> Batch {
        Batch {
            s: gather(ts, d.state, |t| &t.state),
            s2: gather(ts, d.state, |t| &t.next_state),
            a: gather(ts, d.action, |t| &t.action),
            reward: gather(ts, 1, |t| std::slice::from_ref(&t.reward)),
            not_done: Tensor::from_slice(
                &ts.iter()
                    .map(|t| match (t.terminal, t.horizon) {
                        (true, _) => 0.0f32,
                        (false, h) => gamma.powi(h as i32 - 1) as f32,
                    })
                    .collect::<Vec<_>>(),
            )
            .view([ts.len() as i64, 1]),
            z: gather(ts, d.z, |t| &t.z),
            z2: gather(ts, d.z, |t| &t.next_z),
            k: gather(ts, d.skill, |t| &t.skill),
        }
    }
}

/// Concatenates input parts along the feature axis (e.g. (s, z, k)).
pub fn input(parts: &[&Tensor]) -> Tensor {
    if parts.len() == 1 {
        parts[0].shallow_clone()
    } else {
        Tensor::cat(parts, 1)
    }
}
