//! A checkpoint's acting policies as a file a PyTorch user loads without our code
//! (`learner export`): safetensors with one tensor per layer under the names a
//! `torch.nn.Sequential` of Linear and ReLU layers gives them (`pi_s.0.weight`,
//! `pi_s.0.bias`, `pi_s.2.weight`, ...), the input normalization if the run had one
//! (`pi_s.obs_mean`, `pi_s.obs_inv_std`), and check data computed by the pure-Rust policy
//! (`pi_s.check.inputs`, `pi_s.check.mean_actions` = tanh(mean)). `__metadata__` says how
//! to rebuild the network; `examples/load_policy.py` does it.

use crate::env;
use common::cli::BadInput;
use common::config::Config;
use common::policy::{Head, Inputs, Policy, PolicyWeights, LOG_STD_MAX, LOG_STD_MIN, NORM_CLIP};
use safetensors::tensor::TensorView;
use safetensors::Dtype;
use std::collections::HashMap;
use std::path::Path;

/// Rows of the check inputs per policy.
const CHECK_ROWS: usize = 16;

/// What [`export`] wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExportReport {
    pub out: std::path::PathBuf,
    pub policies: Vec<String>,
    pub tensors: usize,
}

/// The names of a method's policies in the file: EBE-AC's pi_s and pi_z, else `pi`.
fn names(count: usize) -> &'static [&'static str] {
    if count == 2 {
        &["pi_s", "pi_z"]
    } else {
        &["pi"]
    }
}

/// Writes the policies of `checkpoint` (a learner checkpoint with its `config.toml`
/// beside it) to `out`.
pub fn export(checkpoint: &Path, out: &Path) -> anyhow::Result<ExportReport> {
    check_out(checkpoint, out)?;
    let (cfg, policies) = crate::trained::policies(checkpoint)?;
    let names = names(policies.len());
    let mut meta = metadata(&cfg);
    meta.insert("policies".into(), names.join(","));
    let mut tensors: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let inputs = cfg.algo.method.spec().policies;
    for ((p, name), what) in policies.iter().zip(names).zip(inputs) {
        describe(&mut meta, name, p, *what);
        layer_tensors(name, p, &mut tensors);
        check_tensors(name, p, cfg.run.seed, &mut tensors)
            .map_err(|e| BadInput(format!("{}: {e}", checkpoint.display())))?;
    }
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .into_iter()
        .map(|(n, shape, v)| (n, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect()))
        .collect();
    let views = bytes
        .iter()
        .map(|(n, shape, b)| Ok((n.clone(), TensorView::new(Dtype::F32, shape.clone(), b)?)))
        .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
    let count = views.len();
    let file = safetensors::tensor::serialize(views, &Some(meta))?;
    common::files::write_whole(out, &file)
        .map_err(|e| BadInput(format!("--out {}: {e}", out.display())))?;
    Ok(ExportReport {
        out: out.to_path_buf(),
        policies: names.iter().map(|s| s.to_string()).collect(),
        tensors: count,
    })
}

/// Refuses an `--out` that would destroy something: the checkpoint itself, a file a run
/// directory already has (its checkpoint, CSVs, config), or anything that is not a regular
/// file (a device, a directory, a symlink, a FIFO). A new name anywhere, a run directory
/// included, or an earlier export's file is fine.
fn check_out(checkpoint: &Path, out: &Path) -> Result<(), BadInput> {
    let bad = |why: &str| Err(BadInput(format!("--out {}: {why}", out.display())));
    let Ok(meta) = std::fs::symlink_metadata(out) else {
        return Ok(());
    };
    if !meta.file_type().is_file() {
        return bad("exists and is not a regular file; name a new file");
    }
    let same = |a: &Path, b: &Path| matches!((a.canonicalize(), b.canonicalize()), (Ok(a), Ok(b)) if a == b);
    if same(checkpoint, out) {
        return bad("is the checkpoint being exported");
    }
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if dir.join("config.toml").is_file()
        && (dir.join("checkpoint.safetensors").exists() || dir.join("checkpoints").is_dir())
        && !is_export(out)
    {
        return bad("is a file of the run in its directory; name a new file");
    }
    Ok(())
}

/// Whether `path` holds a file `export` wrote (its metadata names the format).
fn is_export(path: &Path) -> bool {
    std::fs::read(path).ok().is_some_and(|bytes| {
        safetensors::SafeTensors::read_metadata(&bytes)
            .ok()
            .and_then(|(_, m)| m.metadata().clone())
            .and_then(|m| m.get("format").cloned())
            .is_some_and(|f| f.starts_with("ebe-ac policies"))
    })
}

/// The run-wide metadata: method, task, sizes, and how the network computes.
fn metadata(cfg: &Config) -> HashMap<String, String> {
    let spec = env::spec(cfg.run.task, &cfg.env);
    let method = cfg.algo.method.spec();
    let skill = cfg.skill_dim();
    let (head, output) = match method.head {
        Head::SquashedGaussian => ("squashed_gaussian", "mean (action_size) then log_std (action_size); action = tanh(mean) deterministic, tanh(mean + exp(log_std) * N(0, 1)) sampled".to_string()),
        Head::Deterministic { noise } => ("deterministic", format!("mean (action_size); action = tanh(mean) deterministic, clamp(tanh(mean) + {noise} * N(0, 1), -1, 1) sampled")),
    };
    [
        ("format", "ebe-ac policies, layout version 1".to_string()),
        ("exporter", format!("learner {}", env!("CARGO_PKG_VERSION"))),
        ("method", cfg.algo.method.name().to_string()),
        ("task", cfg.run.task.name().to_string()),
        ("observation_size", spec.state_dim.to_string()),
        ("z_size", spec.z_dim.to_string()),
        ("skill_size", skill.to_string()),
        ("action_size", spec.action_dim.to_string()),
        ("activation", "relu".to_string()),
        ("head", head.to_string()),
        ("output", output),
        ("log_std_clamp", format!("{LOG_STD_MIN},{LOG_STD_MAX}")),
        (
            "normalization",
            if cfg.algo.normalize_observations {
                format!("clamp((x - obs_mean) * obs_inv_std, -{NORM_CLIP}, {NORM_CLIP})")
            } else {
                "none".to_string()
            },
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// The metadata of policy `name`: its input (what is concatenated), sizes, layout hash.
fn describe(meta: &mut HashMap<String, String>, name: &str, p: &PolicyWeights, what: Inputs) {
    let mut input = vec!["observation"];
    if what.z {
        input.push("z");
    }
    if what.skill {
        input.push("skill");
    }
    let l = &p.layout;
    let hidden: Vec<String> = l.hidden.iter().map(|h| h.to_string()).collect();
    for (k, v) in [
        ("input", input.join(",")),
        ("input_size", l.input.to_string()),
        ("hidden_sizes", hidden.join(",")),
        ("normalized", l.normalized.to_string()),
        ("layout_hash", format!("{:#018x}", l.hash())),
    ] {
        meta.insert(format!("{name}.{k}"), v);
    }
}

/// The flat weights (`common::policy` layout) as Sequential-named tensors.
fn layer_tensors(name: &str, p: &PolicyWeights, out: &mut Vec<(String, Vec<usize>, Vec<f32>)>) {
    let l = &p.layout;
    let mut off = 0;
    let mut take = |n: usize| {
        let v = p.weights[off..off + n].to_vec();
        off += n;
        v
    };
    if l.normalized {
        out.push((format!("{name}.obs_mean"), vec![l.input], take(l.input)));
        out.push((format!("{name}.obs_inv_std"), vec![l.input], take(l.input)));
    }
    for (i, w) in l.sizes().windows(2).enumerate() {
        // Linear layers sit at 0, 2, 4, ... of the Sequential, ReLUs between them.
        let at = 2 * i;
        out.push((
            format!("{name}.{at}.weight"),
            vec![w[1], w[0]],
            take(w[0] * w[1]),
        ));
        out.push((format!("{name}.{at}.bias"), vec![w[1]], take(w[1])));
    }
}

/// Seeded standard-normal inputs and the pure-Rust policy's deterministic actions on them.
fn check_tensors(
    name: &str,
    p: &PolicyWeights,
    seed: u64,
    out: &mut Vec<(String, Vec<usize>, Vec<f32>)>,
) -> anyhow::Result<()> {
    let mut policy = Policy::new(p.layout.clone(), p.weights.clone())?;
    let (n_in, n_act) = (p.layout.input, p.layout.action);
    let mut rng = common::Rng::new(seed ^ 0x0e_c0de);
    let inputs: Vec<f32> = (0..CHECK_ROWS * n_in)
        .map(|_| rng.normal() as f32)
        .collect();
    let mut actions = vec![0.0; CHECK_ROWS * n_act];
    for (x, a) in inputs.chunks(n_in).zip(actions.chunks_mut(n_act)) {
        policy.act(x, None, a);
    }
    out.push((
        format!("{name}.check.inputs"),
        vec![CHECK_ROWS, n_in],
        inputs,
    ));
    out.push((
        format!("{name}.check.mean_actions"),
        vec![CHECK_ROWS, n_act],
        actions,
    ));
    Ok(())
}
