//! The run configuration: one typed struct, read from a TOML file in `configs/` and
//! overridden with `--set section.key=value`.
//!
//! Every section rejects unknown keys. Errors name the file (or the `--set` flag), the
//! key and what was expected; binaries turn them into exit code 2 (see [`crate::cli`]).

use crate::policy::PolicyLayout;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which environment a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// UR3 picks a cube and carries it to a target (state 55, z 5).
    PickAndLift,
    /// UR3 grasps a stick and drags a cube with it to a target (state 68, z 7).
    PickAndDrag,
    /// The classic torque-limited pendulum swing-up (state 3, action 1).
    Pendulum,
}

impl Task {
    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::PickAndLift => "pick-and-lift",
            Task::PickAndDrag => "pick-and-drag",
            Task::Pendulum => "pendulum",
        }
    }

    /// The task's own episode length: the paper's 100 steps (B.3), Gym's 200 for Pendulum.
    pub fn episode_steps(self) -> u32 {
        match self {
            Task::PickAndLift | Task::PickAndDrag => 100,
            Task::Pendulum => 200,
        }
    }
}

/// The whole configuration of a run; each field is one TOML section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub run: RunConfig,
    pub env: EnvConfig,
    pub algo: AlgoConfig,
    pub network: NetworkConfig,
    pub replay: ReplayConfig,
    pub ebe: EbeConfig,
    pub diayn: DiaynConfig,
    pub curriculum: CurriculumConfig,
    pub train: TrainConfig,
    pub runtime: RuntimeConfig,
}

/// What to run and with which master seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// The master seed: every other random stream is derived from it.
    pub seed: u64,
    pub task: Task,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            task: Task::PickAndLift,
        }
    }
}

/// Simulation settings shared by the UR3 tasks (Pendulum has its own fixed dynamics).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Episode time limit in env steps (paper B.3: 100; `configs/pendulum/` set Gym's
    /// 200). Reaching it is a time-out.
    pub max_steps: u32,
    /// Simulated seconds per env step (R: 0.05 s, a 20 Hz controller).
    pub control_dt: f32,
    /// Physics substeps per env step (R: 4, i.e. 80 Hz: the fewest that keep the
    /// expert's success rates and the grasp, see docs/measurements.md).
    pub substeps: u32,
    /// Rapier solver iterations per substep (R: 4; 2 are 40 % faster but let a held cube slip; the
    /// multibody's mass matrix, not the contacts, dominates the cost).
    pub solver_iterations: u32,
    /// Force limit of each finger's prismatic motor, N (R: 5 N; 1 N is the Coulomb minimum
    /// for the 0.1 kg cube at friction 1).
    pub finger_force: f32,
    /// Subtracted from the reward of the step on which a failure ends the episode (R, not
    /// in the paper: 0). The paper's per-step rewards are negative distances, so ending an
    /// episode early by pushing the cube pays; a penalty above what a whole episode of
    /// them costs (Pick-and-Lift: ~1.6 per step, ~165) takes that away
    /// (docs/measurements.md, "Failure penalty": 100 only delays the collapse, 200 holds).
    pub failure_penalty: f32,
    /// Added to the reward of every step (R, not in the paper: 0); the reward terms in
    /// `episodes.csv` stay the paper's. A negative offset makes every step cost, so that
    /// ending the episode by success is worth more than holding the cube (docs/learnable.md).
    pub reward_offset: f32,
    /// r_success (T_max - step) is paid this many times over (R, not in the paper: 1). With
    /// a positive `reward_offset`, a scale above the largest step reward makes success
    /// worth more than any continuation (docs/learnable.md).
    pub success_scale: f32,
    /// Pick-and-Lift: moving the cube without grasping it ends the episode as a failure
    /// (the paper: true). Evaluation always applies the task's own rules.
    pub push_terminates: bool,
    /// What an action means (R): the paper's joint velocities, or a Cartesian velocity
    /// of the grasp centre (see [`ActionSpace`]).
    pub action_space: ActionSpace,
    /// Joint speeds are capped at this fraction of the UR3's speed limits (R: 1, the
    /// paper's scaling of the joint velocity actions).
    pub action_scale: f32,
    /// Append the remaining time (1 at reset, 0 at the time limit) to the state, and treat
    /// the time-out as terminal (R, not in the paper: false). With time observed the
    /// episode is a finite-horizon problem and a time-out has no future to bootstrap.
    pub time_feature: bool,
}

impl EnvConfig {
    /// This config with `task`'s own episode rules and the paper's reward, as every
    /// evaluation uses them: the task's time limit (100 steps; Pendulum 200), the pushing
    /// rule, no offset and no penalty. The simulation, the action space and the
    /// observation stay.
    pub fn task_rules(&self, task: Task) -> EnvConfig {
        let paper = EnvConfig::default();
        EnvConfig {
            max_steps: task.episode_steps(),
            push_terminates: paper.push_terminates,
            reward_offset: paper.reward_offset,
            success_scale: paper.success_scale,
            failure_penalty: paper.failure_penalty,
            ..self.clone()
        }
    }
}

/// The meaning of the actions of the UR3 tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionSpace {
    /// The paper (C.1.2): 6 joint velocities scaled to the speed limits and the gripper
    /// signal (7 values).
    JointVelocity,
    /// The grasp centre's velocity (3), its yaw rate (1) and the gripper signal (5
    /// values), turned into joint velocities by damped-least-squares inverse kinematics
    /// that also keeps the gripper pointing down, as the OpenAI Fetch tasks act (R).
    Cartesian,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            max_steps: 100,
            control_dt: 0.05,
            substeps: 4,
            solver_iterations: 4,
            finger_force: 5.0,
            failure_penalty: 0.0,
            reward_offset: 0.0,
            success_scale: 1.0,
            push_terminates: true,
            action_space: ActionSpace::JointVelocity,
            action_scale: 1.0,
            time_feature: false,
        }
    }
}

pub use crate::method::Method;

impl Config {
    /// The size of the skill its episodes carry: `diayn.skill_dim` for a method with
    /// skills, else 0.
    pub fn skill_dim(&self) -> usize {
        if self.algo.method.spec().skills {
            self.diayn.skill_dim
        } else {
            0
        }
    }

    /// The layouts of its method's acting policies, the deployed one first, for a task of
    /// `state`, `z` and `action` sizes.
    pub fn policy_layouts(&self, state: usize, z: usize, action: usize) -> Vec<PolicyLayout> {
        let spec = self.algo.method.spec();
        spec.policies
            .iter()
            .map(|i| PolicyLayout {
                input: i.size(state, z, self.skill_dim()),
                hidden: self.network.actor_hidden.clone(),
                action,
                normalized: self.algo.normalize_observations,
                head: spec.head,
            })
            .collect()
    }
}

/// The SAC core shared by every method (Table 1 of the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlgoConfig {
    pub method: Method,
    pub gamma: f64,
    /// Polyak coefficient of the target critics.
    pub tau: f64,
    /// Adam learning rate of every network and log-temperature.
    pub lr: f64,
    pub batch_size: usize,
    /// Gradient steps after every episode end.
    pub gradient_steps: u32,
    /// Updates start once replay holds this many transitions (R: one batch).
    pub min_replay: usize,
    /// Entropy target of the temperature; `None` means -|A| (SAC v2).
    pub target_entropy: Option<f64>,
    /// Initial log-temperature (0: temperature 1, as CleanRL and SB3).
    pub init_log_temperature: f64,
    /// Episodes that start within the first this many env steps act uniformly at random
    /// (R: 0; SB3's `learning_starts` warm-up).
    pub random_steps: u64,
    /// n-step returns (R: 1, the paper's one-step targets): each stored transition sums the
    /// next up to n rewards and bootstraps from the state after them (none past a terminal).
    pub n_step: u32,
    /// Standardize the states and heuristics the networks see with running means and
    /// variances that the learner keeps (from its batches) and sends with the policy
    /// weights (R: false).
    pub normalize_observations: bool,
    /// The passes the losses are differentiated with: `fast` (hand-written) or
    /// `reference` (the readable autograd losses of `learning::reference`; slower, the same
    /// updates up to float rounding).
    pub backend: Backend,
}

/// How the learner differentiates its losses (`algo.backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    Fast,
    Reference,
}

impl Default for AlgoConfig {
    fn default() -> Self {
        Self {
            method: Method::Sac,
            gamma: 0.99,
            tau: 0.005,
            lr: 3e-4,
            batch_size: 256,
            gradient_steps: 50,
            min_replay: 256,
            target_entropy: None,
            init_log_temperature: 0.0,
            random_steps: 0,
            normalize_observations: false,
            n_step: 1,
            backend: Backend::Fast,
        }
    }
}

/// Hidden widths of the networks (appendix B.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    pub actor_hidden: Vec<usize>,
    pub critic_hidden: Vec<usize>,
    pub discriminator_hidden: Vec<usize>,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64],
            discriminator_hidden: vec![64],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// FIFO capacity in transitions (paper: 1000).
    pub capacity: usize,
    /// Episodes of the scripted expert kept for training beside replay (R: 0), and the
    /// share of every batch drawn from them (RLPD's symmetric sampling is 0.5).
    pub demo_episodes: u32,
    pub demo_share: f64,
    /// Hindsight experience replay (R: 0): this many copies of every step go into replay
    /// with the target relabelled to where the cube got later in the episode.
    pub her_copies: u32,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            capacity: 1000,
            demo_episodes: 0,
            demo_share: 0.0,
            her_copies: 0,
        }
    }
}

/// A value over training: one number, or a list of stages spread evenly over the training
/// steps (EBE-AC's "multiple epsilon", appendix D.5; the expert-start share).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Schedule {
    Constant(f64),
    Stages(Vec<f64>),
}

impl Schedule {
    /// The value in force after `fraction` (0..1) of the training steps.
    pub fn at(&self, fraction: f64) -> f64 {
        match self {
            Schedule::Constant(e) => *e,
            Schedule::Stages(v) => {
                let i = (fraction.clamp(0.0, 1.0) * v.len() as f64) as usize;
                v[i.min(v.len() - 1)]
            }
        }
    }
    pub fn values(&self) -> Vec<f64> {
        match self {
            Schedule::Constant(e) => vec![*e],
            Schedule::Stages(v) => v.clone(),
        }
    }
}

/// When EBE-AC picks pi_s or pi_z.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    Episode,
    Step,
}

/// How EBE-AC's information bonus i(s, a) is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MiEstimator {
    /// log pi_z - log((1-eps) pi_s + eps pi_z): bounded by -log eps.
    Mixture,
    /// log pi_z - log pi_s.
    Kl,
}

/// A temperature that is learned ("auto") or fixed to a number.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NumberOrWord", into = "NumberOrWord")]
pub enum TemperatureSetting {
    Auto,
    Fixed(f64),
}

/// How a [`TemperatureSetting`] is written in TOML.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum NumberOrWord {
    Number(f64),
    Word(String),
}

impl TryFrom<NumberOrWord> for TemperatureSetting {
    type Error = String;
    fn try_from(v: NumberOrWord) -> Result<Self, String> {
        match v {
            NumberOrWord::Number(x) => Ok(TemperatureSetting::Fixed(x)),
            NumberOrWord::Word(w) if w == "auto" => Ok(TemperatureSetting::Auto),
            NumberOrWord::Word(w) => Err(format!("expected \"auto\" or a number, got {w:?}")),
        }
    }
}

impl From<TemperatureSetting> for NumberOrWord {
    fn from(t: TemperatureSetting) -> Self {
        match t {
            TemperatureSetting::Auto => NumberOrWord::Word("auto".into()),
            TemperatureSetting::Fixed(x) => NumberOrWord::Number(x),
        }
    }
}

/// EBE-AC knobs (all (R) but epsilon, see algorithms.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EbeConfig {
    pub epsilon: Schedule,
    pub selection: Selection,
    /// beta, the weight of the information bonus.
    pub mi_weight: f64,
    pub mi_estimator: MiEstimator,
    /// w_z: "auto" (Lagrange multiplier of the entropy bound) or a fixed number (0: ablation).
    pub w_z: TemperatureSetting,
}

impl Default for EbeConfig {
    fn default() -> Self {
        Self {
            epsilon: Schedule::Constant(0.1),
            selection: Selection::Episode,
            mi_weight: 1.0,
            mi_estimator: MiEstimator::Mixture,
            w_z: TemperatureSetting::Auto,
        }
    }
}

/// DIAYN knobs (appendix B.1.3; (R) where marked).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiaynConfig {
    /// L, the skill dimension (paper: 5; at most `transition::SKILL_DIM`).
    pub skill_dim: usize,
    /// lambda_D: weight of the pseudo-reward added to r (R: 0.1).
    pub reward_scale: f64,
    /// Clamp of the discriminator's log-std (R: [-5, 2]).
    pub log_std_min: f64,
    pub log_std_max: f64,
}

impl Default for DiaynConfig {
    fn default() -> Self {
        Self {
            skill_dim: crate::transition::SKILL_DIM,
            reward_scale: 0.1,
            log_std_min: -5.0,
            log_std_max: 2.0,
        }
    }
}

/// Help for exploration beyond the paper (R; all off by default). Acts on training
/// episodes only: evaluation always starts from the task's own reset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurriculumConfig {
    /// The share of training episodes whose first steps are acted by the scripted expert
    /// (a reset curriculum from the states of expert episodes, as Jump-Start RL): one
    /// number or stages spread over training.
    pub expert_start_share: Schedule,
    /// Such an episode hands over to the policy after a number of expert steps drawn
    /// uniformly from 1..=this.
    pub expert_start_max_steps: u32,
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        Self {
            expert_start_share: Schedule::Constant(0.0),
            expert_start_max_steps: 30,
        }
    }
}

/// The training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Env steps of the whole run (paper: 1e6).
    pub total_env_steps: u64,
    /// libtorch intra-op threads of the learner.
    pub threads: usize,
    /// Where run directories are created.
    pub runs_dir: String,
    /// Evaluate the deployed policy every this many episodes (0: only at the end), for this many episodes.
    pub eval_every: u32,
    pub eval_episodes: u32,
    /// A full checkpoint (learner, replay buffer, counters; what `--resume` continues
    /// from) every this many episodes (0: only at the end of the run), keeping the newest
    /// `keep_checkpoints`.
    pub checkpoint_every: u32,
    pub keep_checkpoints: u32,
    /// A non-finite loss or weight: `stop` the learner naming the network, or `skip` the
    /// update block (back to the state before it; stops after more than
    /// `max_skipped_blocks` in a row).
    pub on_non_finite: NonFinite,
    pub max_skipped_blocks: u32,
    /// TensorBoard scalars under `<run>/tb/` (episodes, update blocks, evaluations,
    /// speed): `tensorboard --logdir runs`.
    pub tensorboard: bool,
    /// `learner train-local` (R): act the next episode on a second thread while the
    /// learner trains on the last episode's end, so the next episode acts with weights
    /// one update behind (the distributed runtime's sync mode with `runtime.max_backlog`
    /// = 1). Off: act, then train, one after the other (as the paper).
    pub overlap_acting: bool,
}

/// What the learner does about a non-finite loss or weight (nothing non-finite is ever
/// broadcast either way).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NonFinite {
    Stop,
    Skip,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            total_env_steps: 1_000_000,
            threads: 1,
            runs_dir: "runs".to_string(),
            eval_every: 0,
            eval_episodes: 10,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            on_non_finite: NonFinite::Stop,
            max_skipped_blocks: 10,
            tensorboard: true,
            overlap_acting: false,
        }
    }
}

/// How the distributed learner keeps pace with the actors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// One episode end at a time, in the order the actors sent them: its gradient steps,
    /// then new weights.
    Sync,
    /// Every pending episode end at once, in send order: each its gradient steps (at
    /// `samples_per_insert`, if set), then new weights once.
    Async,
}

/// A bad config value: its key and what was expected.
type Invalid = (&'static str, String);

/// `Ok` if `ok`, else `key` with "expected `want`".
fn check(ok: bool, key: &'static str, want: &str) -> Result<(), Invalid> {
    if ok {
        Ok(())
    } else {
        Err((key, format!("expected {want}")))
    }
}

/// Most episodes an actor may run ahead of the learner (`runtime.max_backlog`).
pub const MAX_BACKLOG: u32 = 256;

/// The distributed runtime (actors, replay and learner as processes over iceoryx2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    pub mode: Mode,
    /// The rate limiter's error buffer, both modes: episodes an actor may finish beyond
    /// those the learner has trained on before it waits (0: strict lockstep, the next
    /// episode acts with the weights its last episode produced).
    pub max_backlog: u32,
    /// Async mode: the replay ratio as Reverb and Acme state it, times each transition is
    /// sampled on average; an episode of `n` steps gets `n * samples_per_insert /
    /// algo.batch_size` gradient steps (fractions carried). 0: `algo.gradient_steps` per
    /// episode, as in sync mode.
    pub samples_per_insert: f64,
    /// Number of actor processes.
    pub actors: u32,
    /// Names the run's services and its directory; set by the launcher.
    pub run_id: String,
    /// Actors also pick up new weights at every step, not only at episode start.
    pub mid_episode_weights: bool,
    /// The iceoryx2 config file every process loads.
    pub iceoryx2_config: String,
    /// Seconds a process waits for a silent peer before it stops with an error.
    pub peer_timeout: f64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Sync,
            max_backlog: 1,
            samples_per_insert: 0.0,
            actors: 1,
            run_id: "default".to_string(),
            mid_episode_weights: false,
            iceoryx2_config: "configs/iceoryx2.toml".to_string(),
            peer_timeout: 60.0,
        }
    }
}

/// A configuration that cannot be used; every variant names where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {error}")]
    Read {
        file: PathBuf,
        /// Shown in the message, not as a separate cause (it would be printed twice).
        error: std::io::Error,
    },
    #[error("{file}: not valid TOML: {message}")]
    Syntax { file: PathBuf, message: String },
    #[error("--set {arg:?}: expected KEY=VALUE with a dotted key, e.g. env.substeps=8")]
    SetSyntax { arg: String },
    #[error("{origin}: key `{key}`: {message}")]
    Invalid {
        origin: String,
        key: String,
        message: String,
    },
}

/// The longest run id: the run's service names (`ebe/<run id>/...`) and its directory
/// must fit iceoryx2's name limits.
pub const MAX_RUN_ID: usize = 64;

/// Checks a run id (`runtime.run_id`, `--run-id`, a sweep's run names): a safe file and
/// service name; `Err` says what is expected.
pub fn check_run_id(id: &str) -> Result<(), String> {
    let ok = !id.is_empty()
        && id.len() <= MAX_RUN_ID
        && !id.starts_with(['.', '-'])
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "a name of 1..={MAX_RUN_ID} letters, digits, '-', '_' or '.', not starting with '.' or '-'"
        ))
    }
}

impl Config {
    /// Reads `file` (or starts from the defaults), applies the `--set` overrides in
    /// order, and checks the result.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Config, ConfigError> {
        let origin = file.map_or_else(|| "defaults".to_string(), |f| f.display().to_string());
        let mut table = match file {
            Some(f) => read_table(f)?,
            None => toml::Table::new(),
        };
        let mut set_keys = Vec::new();
        for arg in sets {
            set_keys.push(apply_set(&mut table, arg)?);
        }
        let config: Config =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                let key = e.path().to_string();
                // A --set key, or a section only a --set named (`--set nosection.x=1`).
                let from_set = set_keys
                    .iter()
                    .any(|k| key.starts_with(k.as_str()) || k.starts_with(&format!("{key}.")));
                let origin = if from_set {
                    format!("--set {key}")
                } else {
                    origin.clone()
                };
                ConfigError::Invalid {
                    origin,
                    key,
                    message: e.into_inner().to_string(),
                }
            })?;
        config
            .validate()
            .map_err(|(key, message)| ConfigError::Invalid {
                // A value given by --set is blamed on the --set, not on the file.
                origin: if set_keys.iter().any(|k| k == key) {
                    format!("--set {key}")
                } else {
                    origin
                },
                key: key.to_string(),
                message,
            })?;
        Ok(config)
    }

    /// Range checks that types alone cannot express: `(key, expected)` on failure.
    /// Every value in range, section by section (the first bad key is reported).
    fn validate(&self) -> Result<(), Invalid> {
        self.validate_env()?;
        self.validate_algo()?;
        self.validate_networks_and_ebe()?;
        self.validate_replay_and_curriculum()?;
        self.validate_diayn_and_train()?;
        self.validate_runtime()
    }

    /// The values of the env: episode length, physics, reward shaping.
    fn validate_env(&self) -> Result<(), Invalid> {
        let e = &self.env;
        check(e.max_steps >= 1, "env.max_steps", "an integer >= 1")?;
        check(
            e.control_dt > 0.0 && e.control_dt.is_finite(),
            "env.control_dt",
            "a positive number of seconds",
        )?;
        check(
            (1..=1000).contains(&e.substeps),
            "env.substeps",
            "an integer in 1..=1000",
        )?;
        check(
            (1..=100).contains(&e.solver_iterations),
            "env.solver_iterations",
            "an integer in 1..=100",
        )?;
        check(
            e.finger_force > 0.0 && e.finger_force.is_finite(),
            "env.finger_force",
            "a positive force in N",
        )?;
        check(
            e.failure_penalty >= 0.0 && e.failure_penalty.is_finite(),
            "env.failure_penalty",
            "a number >= 0 (the reward subtracted on a failure step)",
        )?;
        check(
            e.reward_offset.is_finite(),
            "env.reward_offset",
            "a finite number",
        )?;
        check(
            e.success_scale >= 0.0 && e.success_scale.is_finite(),
            "env.success_scale",
            "a number >= 0",
        )?;
        check(
            e.action_scale > 0.0 && e.action_scale <= 1.0,
            "env.action_scale",
            "a fraction of the joint speed limits in (0, 1]",
        )?;
        Ok(())
    }

    /// The values of the SAC core and its replay sizes.
    fn validate_algo(&self) -> Result<(), Invalid> {
        let a = &self.algo;
        check(
            (0.0..1.0).contains(&a.gamma),
            "algo.gamma",
            "a number in [0, 1)",
        )?;
        check(
            a.tau > 0.0 && a.tau <= 1.0,
            "algo.tau",
            "a number in (0, 1]",
        )?;
        check(
            a.lr > 0.0 && a.lr.is_finite(),
            "algo.lr",
            "a positive number",
        )?;
        check(
            self.replay.capacity >= 1,
            "replay.capacity",
            "an integer >= 1",
        )?;
        check(a.batch_size >= 1, "algo.batch_size", "an integer >= 1")?;
        check(
            a.gradient_steps >= 1,
            "algo.gradient_steps",
            "an integer >= 1 (gradient steps at every episode end)",
        )?;
        check(
            (1..=100).contains(&a.n_step),
            "algo.n_step",
            "an integer in 1..=100",
        )?;
        check(
            a.target_entropy.is_none_or(f64::is_finite),
            "algo.target_entropy",
            "a finite number",
        )?;
        check(
            a.batch_size <= self.replay.capacity,
            "algo.batch_size",
            &format!("at most replay.capacity = {}", self.replay.capacity),
        )?;
        check(
            a.min_replay >= 1 && a.min_replay <= self.replay.capacity,
            "algo.min_replay",
            &format!(
                "an integer in 1..={} (replay.capacity)",
                self.replay.capacity
            ),
        )?;
        check(
            a.init_log_temperature.is_finite(),
            "algo.init_log_temperature",
            "a finite number",
        )?;
        Ok(())
    }

    /// The values of the networks and EBE-AC.
    fn validate_networks_and_ebe(&self) -> Result<(), Invalid> {
        let n = &self.network;
        let widths = |v: &Vec<usize>| !v.is_empty() && v.iter().all(|&w| (1..=4096).contains(&w));
        check(
            widths(&n.actor_hidden),
            "network.actor_hidden",
            "a non-empty list of widths in 1..=4096",
        )?;
        check(
            widths(&n.critic_hidden),
            "network.critic_hidden",
            "a non-empty list of widths in 1..=4096",
        )?;
        check(
            widths(&n.discriminator_hidden),
            "network.discriminator_hidden",
            "a non-empty list of widths in 1..=4096",
        )?;
        let eps = self.ebe.epsilon.values();
        check(
            !eps.is_empty() && eps.iter().all(|&e| e > 0.0 && e < 1.0),
            "ebe.epsilon",
            "a number in (0, 1) or a non-empty list of them",
        )?;
        check(
            self.ebe.mi_weight >= 0.0 && self.ebe.mi_weight.is_finite(),
            "ebe.mi_weight",
            "a number >= 0 (beta, the weight of the information bonus)",
        )?;
        if let TemperatureSetting::Fixed(w) = self.ebe.w_z {
            check(
                w >= 0.0 && w.is_finite(),
                "ebe.w_z",
                "\"auto\" or a number >= 0",
            )?;
        }
        Ok(())
    }

    /// The values of demonstrations, relabelling and expert starts.
    fn validate_replay_and_curriculum(&self) -> Result<(), Invalid> {
        let r = &self.replay;
        check(
            (0.0..1.0).contains(&r.demo_share),
            "replay.demo_share",
            "a share of the batch in [0, 1)",
        )?;
        check(
            (r.demo_share == 0.0) == (r.demo_episodes == 0),
            "replay.demo_episodes",
            "an integer >= 1 when replay.demo_share > 0, and 0 without it",
        )?;
        check(
            r.demo_episodes == 0 || self.run.task != Task::Pendulum,
            "replay.demo_episodes",
            "0 for pendulum (the scripted expert knows the UR3 tasks only)",
        )?;
        check(
            r.her_copies <= 16 && (r.her_copies == 0 || self.run.task != Task::Pendulum),
            "replay.her_copies",
            "an integer in 0..=16, and 0 for pendulum (it has no target)",
        )?;
        let share = self.curriculum.expert_start_share.values();
        check(
            !share.is_empty() && share.iter().all(|s| (0.0..=1.0).contains(s)),
            "curriculum.expert_start_share",
            "a number in [0, 1] or a non-empty list of them",
        )?;
        check(
            share.iter().all(|&s| s == 0.0) || self.run.task != Task::Pendulum,
            "curriculum.expert_start_share",
            "0 for pendulum (the scripted expert knows the UR3 tasks only)",
        )?;
        check(
            self.curriculum.expert_start_max_steps >= 1,
            "curriculum.expert_start_max_steps",
            "an integer >= 1",
        )?;
        Ok(())
    }

    /// The values of DIAYN and the training run.
    fn validate_diayn_and_train(&self) -> Result<(), Invalid> {
        let d = &self.diayn;
        check(
            (1..=crate::transition::SKILL_DIM).contains(&d.skill_dim),
            "diayn.skill_dim",
            &format!("an integer in 1..={}", crate::transition::SKILL_DIM),
        )?;
        check(
            d.reward_scale.is_finite(),
            "diayn.reward_scale",
            "a finite number",
        )?;
        check(
            d.log_std_min < d.log_std_max,
            "diayn.log_std_min",
            "less than diayn.log_std_max",
        )?;
        check(
            self.train.total_env_steps >= 1,
            "train.total_env_steps",
            "an integer >= 1",
        )?;
        check(
            (1..=64).contains(&self.train.threads),
            "train.threads",
            "an integer in 1..=64",
        )?;
        check(
            self.train.eval_every == 0 || self.train.eval_episodes >= 1,
            "train.eval_episodes",
            "an integer >= 1 when train.eval_every > 0",
        )?;
        check(
            self.train.keep_checkpoints >= 1,
            "train.keep_checkpoints",
            "an integer >= 1",
        )?;
        check(
            self.train.max_skipped_blocks >= 1,
            "train.max_skipped_blocks",
            "an integer >= 1",
        )?;
        Ok(())
    }

    /// The values of the distributed runtime.
    fn validate_runtime(&self) -> Result<(), Invalid> {
        let r = &self.runtime;
        let max_actors = crate::cut::MAX_ACTORS as u32;
        check(
            (1..=max_actors).contains(&r.actors),
            "runtime.actors",
            &format!("an integer in 1..={max_actors}"),
        )?;
        if let Err(want) = check_run_id(&r.run_id) {
            return Err(("runtime.run_id", format!("expected {want}")));
        }
        check(
            r.max_backlog <= MAX_BACKLOG,
            "runtime.max_backlog",
            &format!(
                "an integer in 0..={MAX_BACKLOG} (episodes an actor may run ahead of the learner)"
            ),
        )?;
        check(
            r.samples_per_insert >= 0.0 && r.samples_per_insert.is_finite(),
            "runtime.samples_per_insert",
            "a number >= 0 (0: algo.gradient_steps per episode)",
        )?;
        check(
            r.samples_per_insert == 0.0 || r.mode == Mode::Async,
            "runtime.samples_per_insert",
            "0 in sync mode, which trains algo.gradient_steps per episode (set runtime.mode = \"async\" for a ratio per transition)",
        )?;
        check(
            r.peer_timeout > 0.0 && r.peer_timeout.is_finite(),
            "runtime.peer_timeout",
            "a positive number of seconds",
        )?;
        check(
            self.algo.batch_size <= crate::ipc::MAX_BATCH,
            "algo.batch_size",
            &format!("at most {} (one sample response)", crate::ipc::MAX_BATCH),
        )
    }

    /// The directory of the run `runtime.run_id` under `train.runs_dir`.
    pub fn run_dir(&self) -> PathBuf {
        Path::new(&self.train.runs_dir).join(&self.runtime.run_id)
    }

    /// Writes a process's final counters as JSON to `<run dir>/counters/<process>.json`.
    pub fn write_counters(&self, process: &str, json: &str) -> std::io::Result<PathBuf> {
        let dir = self.run_dir().join("counters");
        std::fs::create_dir_all(&dir)?;
        let path = dir.join(format!("{process}.json"));
        // Whole or not at all: a full disk leaves the previous counters, not a 0-byte file.
        let tmp = dir.join(format!("{process}.json.tmp"));
        let written = std::fs::write(&tmp, json).and_then(|()| std::fs::rename(&tmp, &path));
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written.map(|()| path)
    }

    /// The resolved configuration as TOML, e.g. to store it with a run.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Config always serializes")
    }
}

/// Reads `file`; a top-level `base = "other.toml"` (relative to the file) is read first
/// and `file`'s own values override it, section by section (bases may have bases).
fn read_table(file: &Path) -> Result<toml::Table, ConfigError> {
    read_with_bases(file, 0)
}

fn read_with_bases(file: &Path, depth: usize) -> Result<toml::Table, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|error| ConfigError::Read {
        file: file.to_path_buf(),
        error,
    })?;
    let mut table = text
        .parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            file: file.to_path_buf(),
            message: e.to_string(),
        })?;
    if table.is_empty() {
        // An empty file is a mistake (a truncated copy, the wrong path), not "the defaults".
        return Err(ConfigError::Invalid {
            origin: file.display().to_string(),
            key: "(the whole file)".into(),
            message: "empty: expected at least a `base` file or a [run] section".into(),
        });
    }
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let invalid = |message: String| ConfigError::Invalid {
        origin: file.display().to_string(),
        key: "base".into(),
        message,
    };
    let toml::Value::String(name) = base else {
        return Err(invalid(
            "expected the path of a config file to start from".into(),
        ));
    };
    if depth >= 8 {
        return Err(invalid(
            "more than 8 levels of base files (a cycle?)".into(),
        ));
    }
    let path = file.parent().unwrap_or(Path::new(".")).join(name);
    let mut merged = read_with_bases(&path, depth + 1)?;
    merge(&mut merged, table);
    Ok(merged)
}

/// Overrides `into` with `from`: tables merge key by key, other values replace.
fn merge(into: &mut toml::Table, from: toml::Table) {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

/// Applies one `a.b=value` override; returns the dotted key.
fn apply_set(table: &mut toml::Table, arg: &str) -> Result<String, ConfigError> {
    let bad = || ConfigError::SetSyntax {
        arg: arg.to_string(),
    };
    let (key, raw) = arg.split_once('=').ok_or_else(bad)?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(bad());
    }
    // A TOML literal (number, bool, "string", [list]); anything else is a bare string.
    let value = format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
    let (last, sections) = parts.split_last().ok_or_else(bad)?;
    let mut node = table;
    for section in sections {
        let entry = node
            .entry(section.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(ConfigError::Invalid {
                    origin: format!("--set {key}"),
                    key: section.to_string(),
                    message: "is a value, not a section".to_string(),
                })
            }
        };
    }
    node.insert(last.to_string(), value);
    Ok(key.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> tempfile_lite::TempFile {
        tempfile_lite::TempFile::new(text)
    }

    /// A minimal temp file helper, so the tests need no extra crate.
    mod tempfile_lite {
        pub struct TempFile(pub std::path::PathBuf);
        impl TempFile {
            pub fn new(text: &str) -> Self {
                use std::sync::atomic::{AtomicU32, Ordering};
                static N: AtomicU32 = AtomicU32::new(0);
                let p = std::env::temp_dir().join(format!(
                    "cfgtest-{}-{}.toml",
                    std::process::id(),
                    N.fetch_add(1, Ordering::Relaxed)
                ));
                std::fs::write(&p, text).unwrap();
                TempFile(p)
            }
        }
        impl Drop for TempFile {
            fn drop(&mut self) {
                let _ = std::fs::remove_file(&self.0);
            }
        }
    }

    #[test]
    fn defaults_and_overrides() {
        let f = write("[run]\nseed = 5\ntask = \"pick-and-drag\"\n[env]\nsubsteps = 8\n");
        let c = Config::load(
            Some(&f.0),
            &["env.substeps=10".into(), "run.task=pendulum".into()],
        )
        .unwrap();
        assert_eq!(c.run.seed, 5);
        assert_eq!(c.run.task, Task::Pendulum);
        assert_eq!(c.env.substeps, 10);
        assert_eq!(c.env.max_steps, 100);
        let back: Config = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let f = write("[env]\nsubstep = 8\n");
        let msg = Config::load(Some(&f.0), &[]).unwrap_err().to_string();
        assert!(msg.contains(&f.0.display().to_string()), "{msg}");
        assert!(msg.contains("substep"), "{msg}");
        assert!(msg.contains("substeps"), "lists the expected keys: {msg}");
    }

    #[test]
    fn wrong_type_and_range_name_the_key() {
        let msg = Config::load(None, &["env.substeps=\"many\"".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("--set env.substeps") && msg.contains("u32"),
            "{msg}"
        );
        let msg = Config::load(None, &["env.substeps=0".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("env.substeps") && msg.contains("1..=1000"),
            "{msg}"
        );
        for (set, key, want) in [
            ("ebe.epsilon=1.5", "ebe.epsilon", "(0, 1)"),
            ("ebe.epsilon=[0.1, 0]", "ebe.epsilon", "(0, 1)"),
            (
                "algo.batch_size=2000",
                "algo.batch_size",
                "replay.capacity = 1000",
            ),
            ("ebe.w_z=\"sometimes\"", "ebe.w_z", "\"auto\" or a number"),
            ("algo.method=\"ppo\"", "algo.method", "ebe_ac"),
            ("env.failure_penalty=-1", "env.failure_penalty", ">= 0"),
            ("env.action_scale=0", "env.action_scale", "(0, 1]"),
            ("env.success_scale=-1", "env.success_scale", ">= 0"),
            ("env.reward_offset=inf", "env.reward_offset", "finite"),
            (
                "env.action_space=\"polar\"",
                "env.action_space",
                "cartesian",
            ),
            ("algo.n_step=0", "algo.n_step", "1..=100"),
            ("algo.target_entropy=nan", "algo.target_entropy", "finite"),
            ("replay.demo_share=1", "replay.demo_share", "[0, 1)"),
            ("replay.demo_share=0.5", "replay.demo_episodes", ">= 1"),
            ("replay.her_copies=17", "replay.her_copies", "0..=16"),
            (
                "curriculum.expert_start_share=[0.5, 1.5]",
                "curriculum.expert_start_share",
                "[0, 1]",
            ),
            (
                "curriculum.expert_start_max_steps=0",
                "curriculum.expert_start_max_steps",
                ">= 1",
            ),
            ("runtime.max_backlog=257", "runtime.max_backlog", "0..=256"),
            ("algo.backend=\"jax\"", "algo.backend", "reference"),
            (
                "runtime.samples_per_insert=-1",
                "runtime.samples_per_insert",
                ">= 0",
            ),
            (
                "runtime.samples_per_insert=128",
                "runtime.samples_per_insert",
                "sync mode",
            ),
        ] {
            let msg = Config::load(None, &[set.into()]).unwrap_err().to_string();
            assert!(msg.contains(key) && msg.contains(want), "{set}: {msg}");
        }
        for (set, key) in [
            ("runtime.actors=0", "runtime.actors"),
            ("runtime.actors=33", "runtime.actors"),
            ("runtime.run_id=\"a/b\"", "runtime.run_id"),
            ("runtime.run_id=\"..\"", "runtime.run_id"),
            ("runtime.run_id=\"a b\"", "runtime.run_id"),
            ("algo.gradient_steps=0", "algo.gradient_steps"),
            ("ebe.mi_weight=-1e30", "ebe.mi_weight"),
            ("replay.capacity=0", "replay.capacity"),
            ("runtime.mode=\"fast\"", "runtime.mode"),
        ] {
            let msg = Config::load(None, &[set.into()]).unwrap_err().to_string();
            assert!(msg.contains(key), "{set}: {msg}");
        }
        for sets in [
            ["run.task=\"pendulum\"", "replay.her_copies=1"],
            ["run.task=\"pendulum\"", "curriculum.expert_start_share=0.2"],
        ] {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            let msg = Config::load(None, &sets).unwrap_err().to_string();
            assert!(msg.contains("pendulum"), "{sets:?}: {msg}");
        }
        let c = Config::load(None, &["ebe.w_z=0".into(), "ebe.epsilon=[0.1, 0.2]".into()]).unwrap();
        assert_eq!(c.ebe.w_z, TemperatureSetting::Fixed(0.0));
        assert_eq!((c.ebe.epsilon.at(0.2), c.ebe.epsilon.at(0.7)), (0.1, 0.2));
        let msg = Config::load(None, &["run.task=juggle".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("run.task") && msg.contains("pick-and-lift"),
            "{msg}"
        );
    }

    #[test]
    fn a_base_file_is_read_first_and_overridden() {
        let base = write("[env]\nsubsteps = 8\nmax_steps = 50\n[replay]\ncapacity = 5000\n");
        let name = base.0.file_name().unwrap().to_str().unwrap().to_string();
        let f = write(&format!("base = \"{name}\"\n[env]\nmax_steps = 70\n"));
        let c = Config::load(Some(&f.0), &[]).unwrap();
        assert_eq!(
            (c.env.substeps, c.env.max_steps, c.replay.capacity),
            (8, 70, 5000)
        );
        let missing = write("base = \"no-such-file.toml\"\n");
        assert!(matches!(
            Config::load(Some(&missing.0), &[]).unwrap_err(),
            ConfigError::Read { .. }
        ));
        let itself = write("base = \"x\"\n");
        let own = itself.0.file_name().unwrap().to_str().unwrap().to_string();
        std::fs::write(&itself.0, format!("base = \"{own}\"\n")).unwrap();
        let msg = Config::load(Some(&itself.0), &[]).unwrap_err().to_string();
        assert!(msg.contains("base") && msg.contains("cycle"), "{msg}");
    }

    #[test]
    fn run_ids_are_safe_names_of_bounded_length() {
        for good in ["default", "lift-sac-s1", "a.b_c-1", &"x".repeat(MAX_RUN_ID)] {
            assert!(check_run_id(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            ".",
            "..",
            ".hidden",
            "-x",
            "a/b",
            "a b",
            "ü",
            &"x".repeat(MAX_RUN_ID + 1),
        ] {
            assert!(check_run_id(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_bad_set_value_is_blamed_on_the_set_not_on_the_file() {
        let f = write("[algo]\nlr = 0.001\n");
        let msg = Config::load(Some(&f.0), &["algo.lr=-1".into()])
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("--set algo.lr: "), "{msg}");
        // A section that only the --set names is the --set's too.
        let msg = Config::load(Some(&f.0), &["nosection.x=1".into()])
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("--set nosection"), "{msg}");
        let msg = Config::load(None, &["replay.capacity=0".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("replay.capacity") && !msg.contains("batch_size"),
            "{msg}"
        );
        let msg = Config::load(Some(Path::new("/no/such.toml")), &[])
            .unwrap_err()
            .to_string();
        assert_eq!(msg.matches("No such file").count(), 1, "{msg}");
    }

    #[test]
    fn bad_files_and_flags() {
        let missing = Config::load(Some(Path::new("/nonexistent/x.toml")), &[]).unwrap_err();
        assert!(matches!(missing, ConfigError::Read { .. }));
        let f = write("[env\n");
        assert!(matches!(
            Config::load(Some(&f.0), &[]).unwrap_err(),
            ConfigError::Syntax { .. }
        ));
        // An empty file (or one of comments only) is not "the defaults".
        for text in ["", "# nothing yet\n"] {
            let f = write(text);
            let msg = Config::load(Some(&f.0), &[]).unwrap_err().to_string();
            assert!(msg.contains("empty"), "{msg}");
        }
        assert!(matches!(
            Config::load(None, &["nodot=1".into()]).unwrap_err(),
            ConfigError::SetSyntax { .. }
        ));
    }
}
