//! A trained policy read back from a learner checkpoint without libtorch (actors never
//! link it): the run's `config.toml` beside the checkpoint gives the method and layout,
//! the checkpoint's exported policies the flat weights (`common::policy` layout).

use crate::acting::Agent;
use crate::env;
use anyhow::Context;
use common::cli::BadInput;
use common::policy::PolicyWeights;
use common::Config;
use std::path::Path;

/// The run config beside `checkpoint` and an agent acting with its policies.
pub fn load(checkpoint: &Path) -> anyhow::Result<(Config, Agent)> {
    let (cfg, weights) = policies(checkpoint)?;
    let spec = env::spec(cfg.run.task, &cfg.env);
    let mut agent = Agent::new(&cfg, &spec);
    agent
        .set_weights(0, weights)
        .map_err(|e| BadInput(format!("{}: {e}", checkpoint.display())))
        .context("the checkpoint does not fit its config.toml")?;
    Ok((cfg, agent))
}

/// The run config beside `checkpoint` and its acting policies (deployed one first), their
/// layouts from the config; the checkpoint checked against its checksum first.
pub fn policies(checkpoint: &Path) -> anyhow::Result<(Config, Vec<PolicyWeights>)> {
    if !checkpoint.is_file() {
        return Err(BadInput(format!(
            "--checkpoint {}: no such file (a run's checkpoint.safetensors)",
            checkpoint.display()
        ))
        .into());
    }
    common::checkpoints::verify_beside(checkpoint)?;
    let dir = checkpoint.parent().unwrap_or(Path::new("."));
    let cfg = Config::load(Some(&dir.join("config.toml")), &[])?;
    let bytes = std::fs::read(checkpoint)
        .map_err(|e| BadInput(format!("{}: {e}", checkpoint.display())))?;
    let tensors = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| {
        BadInput(format!(
            "{}: not a safetensors file: {e}",
            checkpoint.display()
        ))
    })?;
    let spec = env::spec(cfg.run.task, &cfg.env);
    let layouts = crate::process::layouts(&cfg, &spec);
    let mut weights = Vec::new();
    for (layout, name) in layouts.into_iter().zip(common::policy::CHECKPOINT_POLICIES) {
        let t = tensors.tensor(name).map_err(|_| {
            BadInput(format!(
                "{}: no tensor `{name}`: not a checkpoint of {} by this version (checkpoints carry their exported policies since the learnable profile)",
                checkpoint.display(),
                cfg.algo.method.name()
            ))
        })?;
        anyhow::ensure!(
            t.dtype() == safetensors::Dtype::F32,
            "{}: `{name}` is not f32",
            checkpoint.display()
        );
        let w: Vec<f32> = t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        weights.push(PolicyWeights { layout, weights: w });
    }
    Ok((cfg, weights))
}
