//! Checkpoints: every tensor of the learner's state plus the run's counters, in one
//! safetensors file, next to the run's resolved config.

use anyhow::Context;
use learning::methods::Learner;
use std::collections::BTreeMap;
use std::path::Path;
use tch::Tensor;

/// Where a run stands, saved with the learner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    pub episodes: u64,
    pub env_steps: u64,
    pub learner_steps: u64,
    pub weight_version: u64,
}

const COUNTERS: &str = "run.counters";
const LAYOUT: &str = "run.layout_hashes";

/// Writes the learner's state, the counters, the acting policies' layout hashes and their
/// exported weights.
pub fn save(path: &Path, learner: &dyn Learner, c: Counters) -> anyhow::Result<()> {
    let mut tensors = learner.state();
    let counters = [c.episodes, c.env_steps, c.learner_steps, c.weight_version].map(|x| x as i64);
    tensors.push((COUNTERS.into(), Tensor::from_slice(&counters)));
    let hashes: Vec<i64> = learner
        .policies()
        .iter()
        .map(|p| p.layout.hash() as i64)
        .collect();
    tensors.push((LAYOUT.into(), Tensor::from_slice(&hashes)));
    // The acting weights exactly as broadcast, for readers without the learner (`actor
    // render --checkpoint`); loading ignores them.
    for (p, name) in learner
        .policies()
        .iter()
        .zip(common::policy::CHECKPOINT_POLICIES)
    {
        tensors.push((name.to_string(), Tensor::from_slice(&p.weights)));
    }
    let tmp = path.with_extension("tmp");
    Tensor::write_safetensors(&tensors, &tmp)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Restores a learner from `path`; fails (naming the file) when the checkpoint belongs to
/// another method or network layout.
pub fn load(path: &Path, learner: &mut dyn Learner) -> anyhow::Result<Counters> {
    let named = Tensor::read_safetensors(path)
        .with_context(|| format!("reading checkpoint {}", path.display()))?;
    let state: BTreeMap<String, Tensor> = named.into_iter().collect();
    let hashes = state
        .get(LAYOUT)
        .map(|t| Vec::<i64>::try_from(t).unwrap_or_default())
        .with_context(|| {
            format!(
                "{}: not a checkpoint of this project (no `{LAYOUT}`)",
                path.display()
            )
        })?;
    let want: Vec<i64> = learner
        .policies()
        .iter()
        .map(|p| p.layout.hash() as i64)
        .collect();
    anyhow::ensure!(
        hashes == want,
        "{}: checkpoint of another method or network layout (policy layout hashes {hashes:?}, this config needs {want:?})",
        path.display()
    );
    learner
        .load(&state)
        .with_context(|| format!("{}", path.display()))?;
    let c = Vec::<i64>::try_from(state.get(COUNTERS).context("no counters")?)?;
    anyhow::ensure!(c.len() == 4, "{}: bad counters", path.display());
    Ok(Counters {
        episodes: c[0] as u64,
        env_steps: c[1] as u64,
        learner_steps: c[2] as u64,
        weight_version: c[3] as u64,
    })
}
