//! Observation normalization (`algo.normalize_observations`, R): the learner keeps running
//! means and variances of the states s and the heuristics z of its batches, every network
//! sees `clamp((x - mean) / std, -10, 10)`, and the exported policies carry the statistics
//! in front of their weights so that the actors' pure-Rust policy applies the same
//! transform (`common::policy`). DIAYN skills pass unchanged. Wraps any method.

use super::{saved, Learner, PolicyWeights, Stats};
use crate::batch::{Batch, Dims};
use common::config::Method;
use common::policy::{Inputs, NORM_CLIP};
use std::collections::BTreeMap;
use tch::{Kind, Tensor};

/// Running mean and variance of a vector (Chan et al.'s parallel update over batches).
#[derive(Debug)]
pub struct RunningStats {
    pub count: f64,
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// f32 copies for the transform: mean and 1 / sqrt(var + 1e-8), [1, d].
    mean_t: Tensor,
    inv_std_t: Tensor,
}

impl RunningStats {
    pub fn new(dim: usize) -> Self {
        let mut s = Self {
            count: 0.0,
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            mean_t: Tensor::zeros([1, dim as i64], (Kind::Float, tch::Device::Cpu)),
            inv_std_t: Tensor::ones([1, dim as i64], (Kind::Float, tch::Device::Cpu)),
        };
        s.refresh();
        s
    }

    /// Adds the rows of `x` ([B, d]).
    pub fn update(&mut self, x: &Tensor) {
        let rows = x.size()[0] as f64;
        let d = self.mean.len();
        if rows == 0.0 || d == 0 {
            return;
        }
        let x = Vec::<f32>::try_from(&x.contiguous().view([-1])).expect("f32 batch");
        let (mut bm, mut bv) = (vec![0.0f64; d], vec![0.0f64; d]);
        for row in x.chunks(d) {
            for (m, v) in bm.iter_mut().zip(row) {
                *m += *v as f64 / rows;
            }
        }
        for row in x.chunks(d) {
            for j in 0..d {
                let e = row[j] as f64 - bm[j];
                bv[j] += e * e / rows;
            }
        }
        let total = self.count + rows;
        for j in 0..d {
            let delta = bm[j] - self.mean[j];
            self.mean[j] += delta * rows / total;
            let m2 =
                self.var[j] * self.count + bv[j] * rows + delta * delta * self.count * rows / total;
            self.var[j] = m2 / total;
        }
        self.count = total;
        self.refresh();
    }

    fn refresh(&mut self) {
        let (m, inv) = self.transform();
        let d = m.len() as i64;
        self.mean_t = Tensor::from_slice(&m).view([1, d]);
        self.inv_std_t = Tensor::from_slice(&inv).view([1, d]);
    }

    /// The f32 mean and inverse standard deviation the transform uses.
    pub fn transform(&self) -> (Vec<f32>, Vec<f32>) {
        (
            self.mean.iter().map(|&m| m as f32).collect(),
            self.var
                .iter()
                .map(|&v| (1.0 / (v + 1e-8).sqrt()) as f32)
                .collect(),
        )
    }

    /// `clamp((x - mean) * inv_std, -NORM_CLIP, NORM_CLIP)` of `x` ([B, d]).
    pub fn apply(&self, x: &Tensor) -> Tensor {
        ((x - &self.mean_t) * &self.inv_std_t).clamp(-NORM_CLIP as f64, NORM_CLIP as f64)
    }

    /// count, mean, var as one f64 tensor (for checkpoints).
    fn to_tensor(&self) -> Tensor {
        let mut v = vec![self.count];
        v.extend(&self.mean);
        v.extend(&self.var);
        Tensor::from_slice(&v)
    }

    fn load(&mut self, t: &Tensor, name: &str) -> anyhow::Result<()> {
        let v = Vec::<f64>::try_from(t)?;
        let d = self.mean.len();
        anyhow::ensure!(
            v.len() == 1 + 2 * d,
            "checkpoint tensor `{name}` has {} values, expected {}",
            v.len(),
            1 + 2 * d
        );
        self.count = v[0];
        self.mean.copy_from_slice(&v[1..1 + d]);
        self.var.copy_from_slice(&v[1 + d..]);
        self.refresh();
        Ok(())
    }
}

/// A method whose networks see normalized observations.
pub struct Normalized {
    inner: Box<dyn Learner>,
    inputs: Vec<Inputs>,
    skill: usize,
    s: RunningStats,
    z: RunningStats,
}

impl Normalized {
    pub fn new(inner: Box<dyn Learner>, method: Method, d: Dims) -> Self {
        Self {
            inner,
            inputs: method.spec().policies.to_vec(),
            skill: d.skill,
            s: RunningStats::new(d.state),
            z: RunningStats::new(d.z),
        }
    }

    /// The normalization in front of a policy with `inputs`: s's, then z's, then the
    /// identity for the skill.
    fn prefix(&self, inputs: Inputs) -> Vec<f32> {
        let (sm, si) = self.s.transform();
        let (zm, zi) = self.z.transform();
        let (mut mean, mut inv) = (sm, si);
        if inputs.z {
            mean.extend(zm);
            inv.extend(zi);
        }
        if inputs.skill {
            mean.extend(std::iter::repeat_n(0.0, self.skill));
            inv.extend(std::iter::repeat_n(1.0, self.skill));
        }
        mean.extend(inv);
        mean
    }
}

impl Learner for Normalized {
    fn update(&mut self, b: &Batch) -> Stats {
        self.s.update(&b.s);
        self.z.update(&b.z);
        let normalized = Batch {
            s: self.s.apply(&b.s),
            s2: self.s.apply(&b.s2),
            z: self.z.apply(&b.z),
            z2: self.z.apply(&b.z2),
            a: b.a.shallow_clone(),
            reward: b.reward.shallow_clone(),
            not_done: b.not_done.shallow_clone(),
            k: b.k.shallow_clone(),
        };
        self.inner.update(&normalized)
    }

    fn policies(&self) -> Vec<PolicyWeights> {
        self.inner
            .policies()
            .into_iter()
            .zip(&self.inputs)
            .map(|(p, &inputs)| {
                let mut weights = self.prefix(inputs);
                weights.extend(p.weights);
                let mut layout = p.layout;
                layout.normalized = true;
                PolicyWeights { layout, weights }
            })
            .collect()
    }

    fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = self.inner.state();
        out.push(("obs_norm.s".into(), self.s.to_tensor()));
        out.push(("obs_norm.z".into(), self.z.to_tensor()));
        out
    }

    fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()> {
        self.inner.load(state)?;
        self.s.load(saved(state, "obs_norm.s")?, "obs_norm.s")?;
        self.z.load(saved(state, "obs_norm.z")?, "obs_norm.z")
    }

    fn set_progress(&mut self, fraction: f64) {
        self.inner.set_progress(fraction)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_stats_match_the_whole_data() {
        let data: Vec<f32> = (0..60)
            .map(|i| ((i * 37) % 11) as f32 * 0.5 - 1.0)
            .collect();
        let mut s = RunningStats::new(3);
        for chunk in data.chunks(15) {
            s.update(&Tensor::from_slice(chunk).view([5, 3]));
        }
        for j in 0..3 {
            let col: Vec<f64> = data.iter().skip(j).step_by(3).map(|&v| v as f64).collect();
            let m = col.iter().sum::<f64>() / col.len() as f64;
            let v = col.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / col.len() as f64;
            assert!((s.mean[j] - m).abs() < 1e-12 && (s.var[j] - v).abs() < 1e-12);
        }
        assert_eq!(s.count, 20.0);
        let x = Tensor::from_slice(&[s.mean[0] as f32 + 1e6, 0.0, 0.0]).view([1, 3]);
        let y = Vec::<f32>::try_from(&s.apply(&x).view([-1])).unwrap();
        assert_eq!(y[0], NORM_CLIP, "clipped");
    }
}
