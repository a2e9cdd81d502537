//! The sizes of an env that the learner's networks are built for.

use actor::env;
use common::Config;
use learning::batch::Dims;

/// The sizes the learner needs for the env of `cfg`.
pub fn dims(cfg: &Config, spec: &env::EnvSpec) -> Dims {
    Dims {
        state: spec.state_dim,
        z: spec.z_dim,
        action: spec.action_dim,
        skill: cfg.skill_dim(),
    }
}
