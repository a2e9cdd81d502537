//! Pendulum swing-up with the classic dynamics (as in Gym's `Pendulum-v1`): max torque 2,
//! max speed 8, dt 0.05, 200 steps, reward -(theta^2 + 0.1 theta_dot^2 + 0.001 u^2).
//!
//! State `[cos theta, sin theta, theta_dot]`; action 1 value in (-1, 1) scaled to the max
//! torque; no terminal states, every episode ends by truncation at 200 steps.
//! The heuristic z (for EBE-AC tests) is `[theta / pi, (E - E_top) / E_top]`, the
//! normalized angle and energy gap, the quantities a hand-written swing-up controller uses.

use super::{Env, EnvSpec, Observation, Outcome, Step, MAX_TERMS};
use common::{Rng, Task};
use std::f64::consts::PI;

pub const MAX_TORQUE: f64 = 2.0;
pub const MAX_SPEED: f64 = 8.0;
pub const DT: f64 = 0.05;
pub const G: f64 = 10.0;
pub const MASS: f64 = 1.0;
pub const LENGTH: f64 = 1.0;
/// Gym's episode length, the default (`env.max_steps` sets another).
pub const EPISODE_STEPS: u32 = 200;

const TERMS: &[&str] = &["angle", "velocity", "torque"];

/// The pendulum env; theta = 0 is upright.
pub struct Pendulum {
    spec: EnvSpec,
    theta: f64,
    theta_dot: f64,
    t: u32,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

/// The sizes and term names of a Pendulum of `max_steps`-step episodes.
pub fn spec(max_steps: u32) -> EnvSpec {
    EnvSpec {
        task: Task::Pendulum,
        state_dim: 3,
        z_dim: 2,
        action_dim: 1,
        term_names: TERMS,
        max_steps,
        timeout_terminal: false,
    }
}

impl Pendulum {
    /// Episodes of Gym's 200 steps.
    pub fn new() -> Self {
        Self::with_max_steps(EPISODE_STEPS)
    }

    /// Episodes of `max_steps` steps (`env.max_steps`), then a time-out.
    pub fn with_max_steps(max_steps: u32) -> Self {
        Self {
            spec: spec(max_steps),
            theta: 0.0,
            theta_dot: 0.0,
            t: 0,
        }
    }

    /// Puts the pendulum in a given state (for tests and constructed cases).
    pub fn set_state(&mut self, theta: f64, theta_dot: f64) {
        self.theta = theta;
        self.theta_dot = theta_dot;
    }

    fn observe(&self) -> Observation {
        let e_top = MASS * G * LENGTH;
        let energy = 0.5 * MASS * LENGTH * LENGTH * self.theta_dot * self.theta_dot
            + MASS * G * LENGTH * self.theta.cos();
        Observation {
            state: vec![
                self.theta.cos() as f32,
                self.theta.sin() as f32,
                self.theta_dot as f32,
            ],
            z: vec![
                (angle_normalize(self.theta) / PI) as f32,
                ((energy - e_top) / e_top) as f32,
            ],
        }
    }
}

/// Wraps an angle into [-pi, pi).
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Env for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Observation {
        let mut rng = Rng::new(seed);
        self.theta = rng.range(-PI, PI);
        self.theta_dot = rng.range(-1.0, 1.0);
        self.t = 0;
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> Step {
        let u = (action[0].clamp(-1.0, 1.0) as f64) * MAX_TORQUE;
        let th = angle_normalize(self.theta);
        let mut terms = [0.0f32; MAX_TERMS];
        terms[0] = -(th * th) as f32;
        terms[1] = -(0.1 * self.theta_dot * self.theta_dot) as f32;
        terms[2] = -(0.001 * u * u) as f32;
        let acc = 3.0 * G / (2.0 * LENGTH) * self.theta.sin() + 3.0 / (MASS * LENGTH * LENGTH) * u;
        self.theta_dot = (self.theta_dot + acc * DT).clamp(-MAX_SPEED, MAX_SPEED);
        self.theta += self.theta_dot * DT;
        self.t += 1;
        let outcome = if self.t >= self.spec.max_steps {
            Outcome::TimeOut
        } else {
            Outcome::Running
        };
        Step {
            obs: self.observe(),
            reward: terms[0] + terms[1] + terms[2],
            terms,
            outcome,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_dynamics_and_reward() {
        let mut p = Pendulum::new();
        p.reset(3);
        p.set_state(PI, 0.0); // hanging down, at rest
        let s = p.step(&[0.5]);
        // u = 1: reward = -(pi^2 + 0 + 0.001)
        assert!((s.reward as f64 + PI * PI + 0.001).abs() < 1e-5);
        // theta_dot = (3g/2l sin(pi) + 3u) dt = 0.15
        assert!((s.obs.state[2] as f64 - 0.15).abs() < 1e-6);
        p.set_state(0.0, 100.0);
        let s = p.step(&[0.0]);
        assert_eq!(s.obs.state[2], MAX_SPEED as f32, "speed is clipped");
        assert_eq!(s.terms[1], -(0.1 * 100.0 * 100.0) as f32);
    }

    #[test]
    fn two_hundred_steps_then_truncation() {
        let mut p = Pendulum::new();
        p.reset(1);
        for t in 1..=EPISODE_STEPS {
            let s = p.step(&[1.0]);
            assert_eq!(s.outcome.is_truncated(), t == EPISODE_STEPS);
            assert!(!s.outcome.is_terminal());
        }
    }

    #[test]
    fn the_configured_episode_length_is_the_one_that_runs() {
        // Issue: a Pendulum run's resolved config said max_steps = 100 and ran 200.
        let mut cfg = common::config::EnvConfig {
            max_steps: 50,
            ..Default::default()
        };
        let mut p = super::super::make(Task::Pendulum, &cfg);
        p.reset(1);
        let steps = (1..).find(|_| p.step(&[0.0]).outcome.is_truncated());
        assert_eq!(steps, Some(50));
        cfg.max_steps = 100;
        let rules = cfg.task_rules(Task::Pendulum);
        assert_eq!(
            rules.max_steps, EPISODE_STEPS,
            "evaluation: the task's own 200"
        );
    }

    #[test]
    fn z_at_the_top_is_zero() {
        let mut p = Pendulum::new();
        p.set_state(0.0, 0.0);
        assert_eq!(p.observe().z, vec![0.0, 0.0]);
        p.set_state(PI, 0.0);
        assert!((p.observe().z[1] + 2.0).abs() < 1e-6);
    }
}
