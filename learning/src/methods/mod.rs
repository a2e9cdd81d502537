//! The learning methods, one file each, behind one trait: what the runtime calls at every
//! gradient step, to export the acting policies, and to checkpoint.

pub mod diayn;
pub mod ebe_ac;
pub mod normalize;
pub mod sac;
pub mod td3;

use crate::agent::SacAgent;
use crate::batch::{Batch, Dims};
use crate::optim::{ScalarAdam, Temperature};
use common::config::{Config, Method, TemperatureSetting};
use common::policy::PolicyWeights;
use common::Rng;
use std::collections::BTreeMap;
use tch::Tensor;

/// Named scalars of one gradient step (losses, temperatures, Q, MI term, ...).
pub type Stats = Vec<(&'static str, f64)>;

/// A learning method: gradient steps on batches, and the policies it acts with.
pub trait Learner {
    /// One gradient step on one batch.
    fn update(&mut self, batch: &Batch) -> Stats;
    /// The acting policies, the deployed one first (EBE-AC: pi_s, then pi_z).
    fn policies(&self) -> Vec<PolicyWeights>;
    /// Every tensor that defines the learner's state (networks, targets, optimizer moments,
    /// temperatures, step counters), by name.
    fn state(&self) -> Vec<(String, Tensor)>;
    /// Restores [`Self::state`]; fails naming the first missing or mis-shaped tensor.
    fn load(&mut self, state: &BTreeMap<String, Tensor>) -> anyhow::Result<()>;
    /// Tells the learner how far training is (0..1), for schedules (EBE-AC's epsilon).
    fn set_progress(&mut self, _fraction: f64) {}
}

/// The temperature of a new agent: learned from `init_log_temperature` towards -|A| (or
/// the configured target), or fixed.
pub fn temperature(cfg: &Config, setting: TemperatureSetting, action: usize) -> Temperature {
    match setting {
        TemperatureSetting::Auto => Temperature::Learned {
            log_w: cfg.algo.init_log_temperature,
            target_entropy: cfg.algo.target_entropy.unwrap_or(-(action as f64)),
            lr: cfg.algo.lr,
            adam: ScalarAdam::default(),
        },
        TemperatureSetting::Fixed(w) => Temperature::Fixed(w),
    }
}

/// The learner of `cfg.algo.method` for a task of sizes `dims`, initialized from `seed`
/// (with `algo.normalize_observations`, behind the normalization).
pub fn build(cfg: &Config, dims: Dims, seed: u64) -> Box<dyn Learner> {
    let mut rng = Rng::derive(seed, 0x1ea7);
    let method: Box<dyn Learner> = match cfg.algo.method {
        Method::Sac | Method::SacZ => Box::new(sac::Sac::new(cfg, dims, &mut rng)),
        Method::Diayn | Method::DiaynZ => Box::new(diayn::Diayn::new(cfg, dims, &mut rng)),
        Method::EbeAc | Method::EbeAcDiayn => Box::new(ebe_ac::EbeAc::new(cfg, dims, &mut rng)),
        Method::Td3 => Box::new(td3::Td3::new(cfg, dims, &mut rng)),
    };
    if cfg.algo.normalize_observations {
        Box::new(normalize::Normalized::new(method, cfg.algo.method, dims))
    } else {
        method
    }
}

/// The flat weights of an agent's policy.
pub fn export(agent: &SacAgent) -> PolicyWeights {
    // Never an empty vector in place of weights that cannot be read: actors would get it.
    let weights = Vec::<f32>::try_from(&agent.policy.net.params.detach())
        .expect("the policy's parameters are one f32 tensor");
    PolicyWeights {
        layout: agent.policy.layout(),
        weights,
    }
}

/// Names a tensor of an agent's state.
fn key(prefix: &str, name: &str) -> String {
    format!("{prefix}.{name}")
}

/// The state of one SAC agent under `prefix`.
pub fn agent_state(prefix: &str, a: &SacAgent, out: &mut Vec<(String, Tensor)>) {
    let scalars = |v: &[f64]| Tensor::from_slice(v);
    out.push((key(prefix, "policy"), a.policy.net.params.detach().copy()));
    out.push((key(prefix, "critic"), a.critic.params.detach().copy()));
    out.push((key(prefix, "target"), a.target.params.copy()));
    out.push((key(prefix, "policy_adam_m"), a.policy_opt.m.copy()));
    out.push((key(prefix, "policy_adam_v"), a.policy_opt.v.copy()));
    out.push((key(prefix, "critic_adam_m"), a.critic_opt.m.copy()));
    out.push((key(prefix, "critic_adam_v"), a.critic_opt.v.copy()));
    let (log_w, m, v, t) = match &a.temperature {
        Temperature::Learned { log_w, adam, .. } => (*log_w, adam.m, adam.v, adam.t as f64),
        Temperature::Fixed(w) => (*w, 0.0, 0.0, -1.0),
    };
    out.push((
        key(prefix, "counters"),
        scalars(&[a.policy_opt.t as f64, a.critic_opt.t as f64, log_w, m, v, t]),
    ));
    let noise = a.noise.state().map(|w| w as i64);
    out.push((key(prefix, "noise"), Tensor::from_slice(&noise)));
}

/// The saved tensor `name`.
fn saved<'a>(state: &'a BTreeMap<String, Tensor>, name: &str) -> anyhow::Result<&'a Tensor> {
    state
        .get(name)
        .ok_or_else(|| anyhow::anyhow!("checkpoint has no tensor `{name}`"))
}

/// The `N` values of the saved tensor `name`, checking their number.
fn saved_values<T, const N: usize>(
    state: &BTreeMap<String, Tensor>,
    name: &str,
) -> anyhow::Result<[T; N]>
where
    Vec<T>: for<'t> TryFrom<&'t Tensor, Error = tch::TchError>,
{
    let values = Vec::<T>::try_from(saved(state, name)?)?;
    values.try_into().map_err(|v: Vec<T>| {
        anyhow::anyhow!(
            "checkpoint tensor `{name}` has {} values, expected {N}",
            v.len()
        )
    })
}

/// Copies a saved tensor into a live one, checking the shape.
fn restore(state: &BTreeMap<String, Tensor>, name: &str, into: &Tensor) -> anyhow::Result<()> {
    let saved = saved(state, name)?;
    anyhow::ensure!(
        saved.size() == into.size(),
        "checkpoint tensor `{name}` has shape {:?}, this learner expects {:?}",
        saved.size(),
        into.size()
    );
    let _guard = tch::no_grad_guard();
    into.shallow_clone().copy_(saved);
    Ok(())
}

/// Restores one SAC agent saved by [`agent_state`].
pub fn load_agent(
    prefix: &str,
    a: &mut SacAgent,
    state: &BTreeMap<String, Tensor>,
) -> anyhow::Result<()> {
    restore(state, &key(prefix, "policy"), &a.policy.net.params)?;
    restore(state, &key(prefix, "critic"), &a.critic.params)?;
    restore(state, &key(prefix, "target"), &a.target.params)?;
    restore(state, &key(prefix, "policy_adam_m"), &a.policy_opt.m)?;
    restore(state, &key(prefix, "policy_adam_v"), &a.policy_opt.v)?;
    restore(state, &key(prefix, "critic_adam_m"), &a.critic_opt.m)?;
    restore(state, &key(prefix, "critic_adam_v"), &a.critic_opt.v)?;
    let name = key(prefix, "counters");
    let c: [f64; 6] = saved_values(state, &name)?;
    a.policy_opt.t = c[0] as i64;
    a.critic_opt.t = c[1] as i64;
    let words: [i64; 6] = saved_values(state, &key(prefix, "noise"))?;
    a.noise = Rng::from_state(words.map(|w| w as u64));
    match &mut a.temperature {
        Temperature::Learned { log_w, adam, .. } => {
            anyhow::ensure!(
                c[5] >= 0.0,
                "checkpoint `{name}`: a fixed temperature, this learner learns it"
            );
            *log_w = c[2];
            *adam = ScalarAdam {
                m: c[3],
                v: c[4],
                t: c[5] as i64,
            };
        }
        Temperature::Fixed(w) => {
            anyhow::ensure!(
                c[5] < 0.0 && c[2] == *w,
                "checkpoint `{name}`: temperature differs from the config"
            );
        }
    }
    Ok(())
}
