//! `ebe_ac._native`: the environments of the `actor` crate for Python, one class, `Env`,
//! that the Gymnasium wrappers in `python/ebe_ac/envs.py` drive. The physics, the rules and
//! the rewards are the Rust ones, called directly: a step through Python is the same step
//! `actor bench-env` times, bit for bit.

use actor::env::{self, ur3, Env as _, Observation, Outcome};
use actor::expert::Expert;
use common::config::{Config, Task};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// The environment itself: a UR3 task (with its scripted expert and its scene for pictures)
/// or Pendulum.
enum Inner {
    Ur3 {
        env: Box<ur3::Ur3Env>,
        expert: Expert,
    },
    Other(Box<dyn env::Env>),
}

/// One environment of `task` under a config (`--config FILE` and `--set` overrides, as
/// the binaries take them).
#[pyclass(unsendable)]
struct Env {
    inner: Inner,
    spec: env::EnvSpec,
    obs: Option<Observation>,
}

fn bad(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The outcome of a step as (success, failure kind or "", time-out).
fn outcome(o: Outcome) -> (bool, String, bool) {
    match o {
        Outcome::Success => (true, String::new(), false),
        Outcome::Failure(f) => (false, format!("{f:?}"), false),
        Outcome::TimeOut => (false, String::new(), true),
        Outcome::Running => (false, String::new(), false),
    }
}

#[pymethods]
impl Env {
    /// `task`: pick-and-lift, pick-and-drag or pendulum; `config`: a TOML file or None;
    /// `sets`: overrides such as `env.action_space="cartesian"`; `task_rules`: the
    /// task's own episode rules and the paper's reward, as every evaluation plays them
    /// (`EnvConfig::task_rules`).
    #[new]
    #[pyo3(signature = (task, config=None, sets=Vec::new(), task_rules=false))]
    fn new(
        task: &str,
        config: Option<std::path::PathBuf>,
        sets: Vec<String>,
        task_rules: bool,
    ) -> PyResult<Self> {
        let mut all = vec![format!("run.task={task:?}")];
        all.extend(sets);
        let mut cfg = Config::load(config.as_deref(), &all).map_err(bad)?;
        if task_rules {
            cfg.env = cfg.env.task_rules(cfg.run.task);
        }
        let spec = env::spec(cfg.run.task, &cfg.env);
        let inner = match ur3::Ur3Task::of(cfg.run.task) {
            Some(t) => Inner::Ur3 {
                env: Box::new(ur3::Ur3Env::new(t, cfg.env.clone())),
                expert: Expert::new(t, cfg.env.action_space),
            },
            None => Inner::Other(env::make(cfg.run.task, &cfg.env)),
        };
        Ok(Self {
            inner,
            spec,
            obs: None,
        })
    }

    /// (state size, z size, action size, step limit, reward term names).
    fn spec(&self) -> (usize, usize, usize, u32, Vec<&'static str>) {
        let s = &self.spec;
        (
            s.state_dim,
            s.z_dim,
            s.action_dim,
            s.max_steps,
            s.term_names.to_vec(),
        )
    }

    /// Starts the episode reset from `seed`; (state, z).
    fn reset(&mut self, seed: u64) -> (Vec<f32>, Vec<f32>) {
        let obs = match &mut self.inner {
            Inner::Ur3 { env, expert } => {
                expert.reset();
                env.reset(seed)
            }
            Inner::Other(env) => env.reset(seed),
        };
        let out = (obs.state.clone(), obs.z.clone());
        self.obs = Some(obs);
        out
    }

    /// One control step with `action` (clamped to [-1, 1]): (state, z, reward, terms,
    /// success, failure kind or "", time-out).
    #[allow(clippy::type_complexity)]
    fn step(
        &mut self,
        action: Vec<f32>,
    ) -> PyResult<(Vec<f32>, Vec<f32>, f32, Vec<f32>, bool, String, bool)> {
        if self.obs.is_none() {
            return Err(PyRuntimeError::new_err("step before reset"));
        }
        if action.len() != self.spec.action_dim {
            return Err(bad(format!(
                "action: expected {} values, got {}",
                self.spec.action_dim,
                action.len()
            )));
        }
        let step = match &mut self.inner {
            Inner::Ur3 { env, .. } => env.step(&action),
            Inner::Other(env) => env.step(&action),
        };
        let (success, failure, timeout) = outcome(step.outcome);
        let terms = step.terms[..self.spec.term_names.len()].to_vec();
        let out = (
            step.obs.state.clone(),
            step.obs.z.clone(),
            step.reward,
            terms,
            success,
            failure,
            timeout,
        );
        self.obs = Some(step.obs);
        Ok(out)
    }

    /// The scripted expert's action for the current observation (UR3 tasks).
    fn expert_action(&mut self) -> PyResult<Vec<f32>> {
        let obs = self
            .obs
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("expert_action before reset"))?;
        match &mut self.inner {
            Inner::Ur3 { expert, .. } => Ok(expert.act(obs)[..self.spec.action_dim].to_vec()),
            Inner::Other(_) => Err(PyRuntimeError::new_err("this task has no scripted expert")),
        }
    }

    /// The scene as (height, width, RGB bytes): the side and top views (UR3 tasks).
    fn render(&self) -> PyResult<(u32, u32, Vec<u8>)> {
        match &self.inner {
            Inner::Ur3 { env, .. } => {
                let pm = actor::render::snapshot(env.scene());
                let rgb = pm
                    .data()
                    .chunks_exact(4)
                    .flat_map(|p| [p[0], p[1], p[2]])
                    .collect();
                Ok((pm.height(), pm.width(), rgb))
            }
            Inner::Other(_) => Err(PyRuntimeError::new_err("this task has no renderer")),
        }
    }
}

/// The reset seed of evaluation episode `index` of a run with master seed `master`: the
/// episodes `learner` evaluates on (`eval.csv`), so that a Python learner can be evaluated
/// on the same ones.
#[pyfunction]
fn eval_seed(master: u64, index: u64) -> u64 {
    common::seeds::eval_seed(master, index)
}

/// The tasks' names, as `Env` takes them.
#[pyfunction]
fn tasks() -> Vec<&'static str> {
    [Task::PickAndLift, Task::PickAndDrag, Task::Pendulum]
        .map(Task::name)
        .to_vec()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_function(wrap_pyfunction!(tasks, m)?)?;
    m.add_function(wrap_pyfunction!(eval_seed, m)?)?;
    Ok(())
}
