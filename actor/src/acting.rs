//! How an actor acts: the method's policies run by the pure-Rust forward pass on the
//! learner's exported weights, EBE-AC's choice between pi_s and pi_z (Eq. 5), DIAYN's
//! skill per episode, and the training aids beyond the paper (an expert start, a random
//! warm-up). Used identically by `learner train-local` and the actor process.

use crate::env::{Env, EnvSpec, Observation, Outcome, Step, MAX_TERMS};
use crate::expert::Expert;
use common::config::{Config, Schedule, Selection};
use common::method::MethodSpec;
use common::policy::{Inputs, Policy, PolicyLayout, PolicyWeights};
use common::transition::{fill, Acting, EpisodeId, SKILL_DIM};
use common::{Rng, Transition};

/// Weights that do not fit the policies this actor runs.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("got {got} policies, method {method} acts with {want}")]
    Count {
        method: &'static str,
        got: usize,
        want: usize,
    },
    #[error("policy {index}: layout {got:?} does not take this task's input of size {want}")]
    Input {
        index: usize,
        got: PolicyLayout,
        want: usize,
    },
    #[error("policy {index}: {source}")]
    Size {
        index: usize,
        #[source]
        source: common::policy::WrongSize,
    },
}

/// The acting agent of one actor.
pub struct Agent {
    method: &'static MethodSpec,
    inputs: Vec<Inputs>,
    input_sizes: Vec<usize>,
    action_dim: usize,
    policies: Vec<Policy>,
    version: u64,
    selection: Selection,
    epsilon: Schedule,
    skill_dim: usize,
    /// The expert-start curriculum: the expert, the share of episodes it starts, and the
    /// most steps it acts (`[curriculum]`).
    expert: Option<Expert>,
    expert_share: Schedule,
    expert_max_steps: u32,
    /// The expert acts every step of every episode (a demonstrator).
    demonstrator: bool,
    /// Episodes starting before this many env steps act at random (`algo.random_steps`).
    random_until: f64,
    /// This episode's stream (action noise, policy choice, skill).
    rng: Rng,
    /// This episode's policy (index into `policies`) and skill, the expert steps still to
    /// come, and whether it acts at random.
    current: usize,
    skill: [f32; SKILL_DIM],
    expert_steps_left: u32,
    random: bool,
    /// The policy `act_deterministic` runs: 0 (pi_s, the deployed one) or 1 (EBE-AC's pi_z).
    evaluated: usize,
    buf: Vec<f32>,
}

impl Agent {
    /// An agent for `cfg`'s method on an env of `spec`.
    pub fn new(cfg: &Config, spec: &EnvSpec) -> Self {
        let method = cfg.algo.method.spec();
        let inputs = method.policies.to_vec();
        let skill_dim = cfg.skill_dim();
        let input_sizes = inputs
            .iter()
            .map(|i| i.size(spec.state_dim, spec.z_dim, skill_dim))
            .collect();
        Self {
            method,
            inputs,
            input_sizes,
            action_dim: spec.action_dim,
            policies: Vec::new(),
            version: 0,
            selection: cfg.ebe.selection,
            epsilon: cfg.ebe.epsilon.clone(),
            skill_dim,
            expert: crate::env::ur3::Ur3Task::of(spec.task)
                .map(|task| Expert::new(task, cfg.env.action_space)),
            expert_share: cfg.curriculum.expert_start_share.clone(),
            expert_max_steps: cfg.curriculum.expert_start_max_steps,
            demonstrator: false,
            random_until: cfg.algo.random_steps as f64 / cfg.train.total_env_steps as f64,
            rng: Rng::new(0),
            current: 0,
            skill: [0.0; SKILL_DIM],
            expert_steps_left: 0,
            random: false,
            evaluated: 0,
            buf: Vec::new(),
        }
    }

    /// An agent that is the scripted expert for whole episodes (UR3 tasks), for
    /// demonstrations.
    pub fn demonstrator(cfg: &Config, spec: &EnvSpec) -> Self {
        Self {
            demonstrator: true,
            ..Self::new(cfg, spec)
        }
    }

    /// Installs a new version of the weights (checked against the expected shapes).
    pub fn set_weights(
        &mut self,
        version: u64,
        weights: Vec<PolicyWeights>,
    ) -> Result<(), WeightsError> {
        if weights.len() != self.inputs.len() {
            return Err(WeightsError::Count {
                method: self.method.name,
                got: weights.len(),
                want: self.inputs.len(),
            });
        }
        let mut policies = Vec::with_capacity(weights.len());
        for (index, w) in weights.into_iter().enumerate() {
            if w.layout.input != self.input_sizes[index] || w.layout.action != self.action_dim {
                return Err(WeightsError::Input {
                    index,
                    got: w.layout,
                    want: self.input_sizes[index],
                });
            }
            policies.push(
                Policy::new(w.layout, w.weights)
                    .map_err(|source| WeightsError::Size { index, source })?,
            );
        }
        self.policies = policies;
        self.version = version;
        Ok(())
    }

    /// The weight version acted with.
    pub fn version(&self) -> u64 {
        self.version
    }

    fn choose(&mut self, fraction: f64) -> usize {
        if self.method.has_heuristic() && self.rng.uniform() < self.epsilon.at(fraction) {
            1
        } else {
            0
        }
    }

    /// Starts the training episode reset from `episode_seed` at training progress
    /// `fraction`, drawing from the episode's acting stream from now on: the DIAYN skill
    /// and, with per-episode selection, the policy; from its curriculum stream, whether and
    /// how long the expert starts it.
    pub fn begin_episode(&mut self, fraction: f64, episode_seed: u64) {
        self.rng = common::seeds::acting_stream(episode_seed);
        for k in &mut self.skill[..self.skill_dim] {
            *k = self.rng.normal() as f32;
        }
        self.current = self.choose(fraction);
        self.random = fraction < self.random_until;
        self.expert_steps_left = 0;
        if let (Some(expert), true) = (&mut self.expert, self.demonstrator) {
            expert.reset();
            self.expert_steps_left = u32::MAX;
        } else if let Some(expert) = &mut self.expert {
            let share = self.expert_share.at(fraction);
            let mut draw = common::seeds::curriculum_stream(episode_seed);
            if share > 0.0 && draw.uniform() < share {
                expert.reset();
                let max = self.expert_max_steps as u64;
                self.expert_steps_left = 1 + (draw.next_u64() % max) as u32;
            }
        }
    }

    pub fn skill(&self) -> &[f32; SKILL_DIM] {
        &self.skill
    }

    /// The epsilon in force at `fraction` (0 for methods without pi_z).
    pub fn epsilon(&self, fraction: f64) -> f64 {
        if self.method.has_heuristic() {
            self.epsilon.at(fraction)
        } else {
            0.0
        }
    }

    /// A sampled action for `obs`, and who produced it: the expert at the start of an
    /// expert-start episode, uniform noise in a warm-up episode, else the policy.
    pub fn act(&mut self, obs: &Observation, fraction: f64, out: &mut [f32]) -> Acting {
        if let (Some(expert), true) = (&mut self.expert, self.expert_steps_left > 0) {
            self.expert_steps_left -= 1;
            out.copy_from_slice(&expert.act(obs)[..out.len()]);
            return Acting::EXPERT;
        }
        if self.random {
            for a in out.iter_mut() {
                *a = self.rng.range(-1.0, 1.0) as f32;
            }
            return Acting::RANDOM;
        }
        if self.selection == Selection::Step {
            self.current = self.choose(fraction);
        }
        let i = self.current;
        self.inputs[i].build(
            &obs.state,
            &obs.z,
            &self.skill[..self.skill_dim],
            &mut self.buf,
        );
        self.policies[i].act(&self.buf, Some(&mut self.rng), out);
        if i == 0 {
            Acting::PLAIN
        } else {
            Acting::HEURISTIC
        }
    }

    /// Has `act_deterministic` run EBE-AC's heuristic policy pi_z instead of the deployed
    /// pi_s (to evaluate what pi_z does on its own). Panics for a method without pi_z.
    pub fn evaluate_heuristic(&mut self) {
        assert!(
            self.method.has_heuristic(),
            "{} has no pi_z",
            self.method.name
        );
        self.evaluated = 1;
    }

    /// The deterministic action tanh(mean) of the deployed policy (EBE-AC: pi_s, or pi_z
    /// after [`Self::evaluate_heuristic`]; DIAYN: with the skill drawn at
    /// `begin_episode`); never the expert or noise.
    pub fn act_deterministic(&mut self, obs: &Observation, out: &mut [f32]) {
        let i = self.evaluated;
        self.inputs[i].build(
            &obs.state,
            &obs.z,
            &self.skill[..self.skill_dim],
            &mut self.buf,
        );
        self.policies[i].act(&self.buf, None, out);
    }
}

/// How one episode went (serializable: `learner train-local` keeps an episode acted but not
/// yet trained on in its checkpoint).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeSummary {
    pub length: u32,
    pub reward: f64,
    pub terms: [f64; MAX_TERMS],
    pub success: bool,
    pub failure: bool,
    pub timeout: bool,
    /// Steps acted by pi_z (EBE-AC's heuristic policy), and by the expert (an expert
    /// start).
    pub heuristic_steps: u32,
    pub expert_steps: u32,
    pub weight_version: u64,
    pub epsilon: f64,
    /// UR3 tasks: the closest the grasp centre came to the object (the least
    /// -r_reaching, m) and the best r_fingers of the episode; NaN for other tasks (JSON
    /// writes NaN as null).
    #[serde(deserialize_with = "nan_from_null")]
    pub closest: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub best_fingers: f64,
}

/// Reads a number that JSON wrote as null because it was NaN.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Plays one episode from reset `seed` with `agent`, handing each transition to `emit`
/// (which may also update the agent, e.g. install newer weights mid-episode).
/// `deterministic` evaluates the deployed policy instead of sampling.
pub fn run_episode(
    env: &mut dyn Env,
    agent: &mut Agent,
    seed: u64,
    fraction: f64,
    deterministic: bool,
    id: EpisodeId,
    mut emit: impl FnMut(&Transition, &mut Agent),
) -> EpisodeSummary {
    let mut obs = env.reset(seed);
    agent.begin_episode(fraction, seed);
    let spec = env.spec();
    let timeout_terminal = spec.timeout_terminal;
    let term = |name: &str| spec.term_names.iter().position(|t| *t == name);
    let (reaching, fingers) = (term("reaching"), term("fingers"));
    let mut summary = EpisodeSummary {
        weight_version: agent.version(),
        epsilon: agent.epsilon(fraction),
        closest: reaching.map_or(f64::NAN, |_| f64::INFINITY),
        best_fingers: fingers.map_or(f64::NAN, |_| f64::NEG_INFINITY),
        ..Default::default()
    };
    let mut action = vec![0.0f32; env.spec().action_dim];
    for step in 0.. {
        let acting = if deterministic {
            agent.act_deterministic(&obs, &mut action);
            Acting::PLAIN
        } else {
            agent.act(&obs, fraction, &mut action)
        };
        let s = env.step(&action);
        let t = transition(
            &obs,
            &action,
            acting,
            &s,
            timeout_terminal,
            id,
            step,
            agent.skill(),
        );
        emit(&t, agent);
        summary.length += 1;
        summary.reward += s.reward as f64;
        for (acc, v) in summary.terms.iter_mut().zip(s.terms) {
            *acc += v as f64;
        }
        match acting {
            Acting::HEURISTIC => summary.heuristic_steps += 1,
            Acting::EXPERT => summary.expert_steps += 1,
            _ => {}
        }
        if let Some(i) = reaching {
            summary.closest = summary.closest.min(-s.terms[i] as f64);
        }
        if let Some(i) = fingers {
            summary.best_fingers = summary.best_fingers.max(s.terms[i] as f64);
        }
        obs = s.obs;
        match s.outcome {
            Outcome::Running => {}
            Outcome::Success => summary.success = true,
            Outcome::Failure(_) => summary.failure = true,
            Outcome::TimeOut => summary.timeout = true,
        }
        if s.outcome.is_done() {
            break;
        }
    }
    summary
}

/// Step `step` of episode `id`: `action` (taken by `acting`) from `obs` led to `s`.
#[allow(clippy::too_many_arguments)]
fn transition(
    obs: &Observation,
    action: &[f32],
    acting: Acting,
    s: &Step,
    timeout_terminal: bool,
    id: EpisodeId,
    step: u32,
    skill: &[f32; SKILL_DIM],
) -> Transition {
    let mut t = Transition {
        reward: s.reward,
        terms: s.terms,
        terminal: s.outcome.is_terminal() || (timeout_terminal && s.outcome.is_truncated()),
        truncated: s.outcome.is_truncated() && !timeout_terminal,
        acting,
        last: s.outcome.is_done(),
        generation: id.generation,
        actor: id.actor,
        episode: id.episode,
        step,
        skill: *skill,
        ..Transition::default()
    };
    fill(&mut t.state, &obs.state);
    fill(&mut t.z, &obs.z);
    fill(&mut t.action, action);
    fill(&mut t.next_state, &s.obs.state);
    fill(&mut t.next_z, &s.obs.z);
    t
}

/// Plays episode `id` again from reset `seed` with the actions it took (`actions`, one
/// `action_dim` row per step, taken by `acting`) and its skill: its plain transitions, as
/// [`run_episode`] handed them out (the env is deterministic given the seed and actions).
/// Stops early if the episode ends before the actions do.
pub fn replay_episode(
    env: &mut dyn Env,
    seed: u64,
    id: EpisodeId,
    skill: &[f32; SKILL_DIM],
    acting: &[Acting],
    actions: &[f32],
) -> Vec<Transition> {
    let mut obs = env.reset(seed);
    let timeout_terminal = env.spec().timeout_terminal;
    let dim = env.spec().action_dim;
    let mut out = Vec::with_capacity(acting.len());
    for (step, (&who, action)) in acting.iter().zip(actions.chunks_exact(dim)).enumerate() {
        let s = env.step(action);
        out.push(transition(
            &obs,
            action,
            who,
            &s,
            timeout_terminal,
            id,
            step as u32,
            skill,
        ));
        if s.outcome.is_done() {
            break;
        }
        obs = s.obs;
    }
    out
}
