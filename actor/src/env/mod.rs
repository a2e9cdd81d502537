//! The environments behind one trait: the two UR3 tasks of the paper (rapier3d) and
//! Pendulum, the classic continuous-control check for the learner.

pub mod cartesian;
pub mod kinematics;
pub mod pendulum;
pub mod ur3;
pub mod ur3_task;

use common::{config::EnvConfig, Task};

pub use common::transition::MAX_TERMS;

/// Sizes and names that a learner or a replay buffer needs to know about an env.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    pub task: Task,
    pub state_dim: usize,
    /// Size of the heuristic vector z = f(s) (0 if the task has none).
    pub z_dim: usize,
    pub action_dim: usize,
    /// Names of the reward terms, in the order of [`Step::terms`].
    pub term_names: &'static [&'static str],
    pub max_steps: u32,
    /// The time-out ends the episode without bootstrapping (`env.time_feature`: time is
    /// observed, so nothing follows the last step).
    pub timeout_terminal: bool,
}

/// What the policy sees after a reset or a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    pub state: Vec<f32>,
    /// The heuristic information z = f(s), computed from simulator facts.
    pub z: Vec<f32>,
}

/// How an episode stands after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Running,
    /// The cube is inside the target sensor (terminal).
    Success,
    /// A failure condition of the task (terminal).
    Failure(Failure),
    /// The step limit was reached: a failed episode, but a truncation for bootstrapping.
    TimeOut,
}

/// The failure conditions of the UR3 tasks (appendix D.1, E.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The cube fell under the table.
    CubeFell,
    /// Pick-and-Lift: the cube was moved without being grasped.
    CubePushed,
    /// Pick-and-Drag: the stick touched the table after a grasp while not grasped.
    StickDropped,
}

impl Outcome {
    /// Success or failure: the episode ends and the value is not bootstrapped.
    pub fn is_terminal(self) -> bool {
        matches!(self, Outcome::Success | Outcome::Failure(_))
    }
    /// The time limit: the episode ends but the value is bootstrapped.
    pub fn is_truncated(self) -> bool {
        self == Outcome::TimeOut
    }
    pub fn is_done(self) -> bool {
        self != Outcome::Running
    }
}

/// The result of one env step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: Observation,
    /// The sum of `terms`.
    pub reward: f32,
    /// Each reward term, named by [`EnvSpec::term_names`]; unused entries are 0.
    pub terms: [f32; MAX_TERMS],
    pub outcome: Outcome,
}

/// An episodic continuous-control environment with actions in (-1, 1)^n (`Send`:
/// `train-local` may act on a second thread).
pub trait Env: Send {
    fn spec(&self) -> &EnvSpec;
    /// Starts an episode whose initial state is determined by `seed` alone.
    fn reset(&mut self, seed: u64) -> Observation;
    /// Applies `action` (each entry clamped to [-1, 1]) for one control period.
    fn step(&mut self, action: &[f32]) -> Step;
}

/// What an env of `task` under `cfg` looks like from outside (sizes, action space, reward
/// terms), without building it: the networks, CSVs and exports need only this.
pub fn spec(task: Task, cfg: &EnvConfig) -> EnvSpec {
    match task {
        Task::Pendulum => pendulum::spec(cfg.max_steps),
        Task::PickAndLift => ur3::spec(ur3::Ur3Task::PickAndLift, cfg),
        Task::PickAndDrag => ur3::spec(ur3::Ur3Task::PickAndDrag, cfg),
    }
}

/// The env of `task` with the simulation settings of `cfg`.
pub fn make(task: Task, cfg: &EnvConfig) -> Box<dyn Env> {
    match task {
        Task::Pendulum => Box::new(pendulum::Pendulum::with_max_steps(cfg.max_steps)),
        Task::PickAndLift => Box::new(ur3::Ur3Env::new(ur3::Ur3Task::PickAndLift, cfg.clone())),
        Task::PickAndDrag => Box::new(ur3::Ur3Env::new(ur3::Ur3Task::PickAndDrag, cfg.clone())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::config::ActionSpace;

    #[test]
    fn the_spec_without_physics_is_the_built_envs() {
        for task in [Task::PickAndLift, Task::PickAndDrag, Task::Pendulum] {
            for action_space in [ActionSpace::JointVelocity, ActionSpace::Cartesian] {
                for time_feature in [false, true] {
                    let cfg = EnvConfig {
                        action_space,
                        time_feature,
                        max_steps: 70,
                        ..Default::default()
                    };
                    let built = make(task, &cfg);
                    assert_eq!(&spec(task, &cfg), built.spec(), "{task:?} {cfg:?}");
                }
            }
        }
    }
}
