//! Evaluation of a deployed policy on the task as specified (its own reset, time limit,
//! success and failure rules; returns in the paper's reward), during training and of a
//! saved checkpoint (`learner eval`).

use crate::checkpoint::{self, Counters};
use crate::dims::dims;
use actor::acting::{run_episode, Agent};
use actor::env;
use common::policy::PolicyWeights;
use common::transition::EpisodeId;
use common::{checkpoints, seeds, Config};
use learning::methods::{self, Learner};
use std::path::Path;

/// How the deployed policy did over evaluation episodes (on the task's own rules; the
/// return is the paper's reward).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EvalReport {
    pub episodes: u32,
    /// The seed the episodes' resets derive from.
    pub seed: u64,
    pub success_rate: f64,
    pub failure_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
}
/// Runs `episodes` deterministic episodes of the deployed policy (the same reset seeds at
/// every evaluation) on the task as specified: its own reset, time limit, success and
/// failure rules, and the paper's reward for the returns.
pub fn evaluate(
    cfg: &Config,
    policies: Vec<PolicyWeights>,
    episodes: u32,
    seed: u64,
) -> anyhow::Result<EvalReport> {
    evaluate_policy(cfg, policies, episodes, seed, false)
}

/// [`evaluate`] with EBE-AC's heuristic policy pi_z acting instead of pi_s if `heuristic`:
/// the same episodes, to see what pi_z reaches on its own.
pub fn evaluate_policy(
    cfg: &Config,
    policies: Vec<PolicyWeights>,
    episodes: u32,
    seed: u64,
    heuristic: bool,
) -> anyhow::Result<EvalReport> {
    // The task's own rules, whatever the training config changed (docs/learnable.md).
    let mut env = env::make(cfg.run.task, &cfg.env.task_rules(cfg.run.task));
    let spec = env.spec().clone();
    let mut agent = Agent::new(cfg, &spec);
    agent.set_weights(0, policies)?;
    if heuristic {
        agent.evaluate_heuristic();
    }
    let mut r = EvalReport {
        episodes,
        seed,
        ..Default::default()
    };
    for e in 0..episodes {
        let s = run_episode(
            env.as_mut(),
            &mut agent,
            seeds::eval_seed(seed, e as u64),
            1.0,
            true,
            EpisodeId {
                actor: u32::MAX,
                generation: 0,
                episode: e,
            },
            |_, _| {},
        );
        r.success_rate += s.success as u32 as f64;
        r.failure_rate += s.failure as u32 as f64;
        r.mean_return += s.reward;
        r.mean_length += s.length as f64;
    }
    let n = episodes.max(1) as f64;
    r.success_rate /= n;
    r.failure_rate /= n;
    r.mean_return /= n;
    r.mean_length /= n;
    Ok(r)
}
/// Loads the run of `checkpoint` (its sibling config.toml) and evaluates its deployed
/// policy on `episodes` episodes (default: the run's `train.eval_episodes`) reset from
/// `seed` (default: the run's master seed): by default the episodes training evaluated on.
pub fn evaluate_checkpoint(
    checkpoint_path: &Path,
    episodes: Option<u32>,
    seed: Option<u64>,
) -> anyhow::Result<EvalReport> {
    if !checkpoint_path.is_file() {
        return Err(common::cli::BadInput(format!(
            "--checkpoint {}: no such file (a run's checkpoint.safetensors)",
            checkpoint_path.display()
        ))
        .into());
    }
    let dir = checkpoint_path.parent().unwrap_or(Path::new("."));
    let config_path = dir.join("config.toml");
    let cfg = Config::load(Some(&config_path), &[])?;
    checkpoints::verify_beside(checkpoint_path)?;
    let (learner, c) =
        load_learner(&cfg, checkpoint_path).map_err(|e| common::cli::BadInput(format!("{e:#}")))?;
    if let Some(net) = non_finite_policy(&learner.policies(), c.learner_steps) {
        return Err(common::cli::BadInput(format!(
            "{}: {net}: not a usable checkpoint",
            checkpoint_path.display()
        ))
        .into());
    }
    let seed = seed.unwrap_or(cfg.run.seed);
    let episodes = episodes.unwrap_or(cfg.train.eval_episodes);
    if episodes == 0 {
        return Err(common::cli::BadInput(format!(
            "{}: train.eval_episodes is 0, so there is nothing to evaluate: give --episodes N (N >= 1)",
            config_path.display()
        ))
        .into());
    }
    evaluate(&cfg, learner.policies(), episodes, seed)
}

/// Reads the learner back from a run's checkpoint (for tests and resumption).
pub fn load_learner(
    cfg: &Config,
    checkpoint_path: &Path,
) -> anyhow::Result<(Box<dyn Learner>, Counters)> {
    let mut learner = methods::build(
        cfg,
        dims(cfg, &env::spec(cfg.run.task, &cfg.env)),
        seeds::learner_seed(cfg.run.seed),
    );
    let c = checkpoint::load(checkpoint_path, learner.as_mut())?;
    Ok((learner, c))
}

/// Names the policy with a non-finite weight, if any.
pub(crate) fn non_finite_policy(policies: &[PolicyWeights], learner_steps: u64) -> Option<String> {
    let i = policies
        .iter()
        .position(|p| p.weights.iter().any(|w| !w.is_finite()))?;
    let name = if policies.len() > 1 {
        ["pi_s", "pi_z"][i.min(1)]
    } else {
        "the policy"
    };
    Some(format!(
        "non-finite weights of {name} after learner step {learner_steps}"
    ))
}
