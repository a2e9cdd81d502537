//! A scripted expert for the UR3 tasks: a phase machine that chooses a grasp-centre pose
//! and reaches it by damped-least-squares inverse kinematics on the arm's Jacobian.
//!
//! It reads only the observation (state s and heuristic z) and acts only through the
//! env's action (joint velocities scaled to the speed limits and the gripper signal, or
//! in the Cartesian mode the grasp centre's velocity, yaw rate and gripper), so it proves
//! that the tasks are solvable under our physics as a policy would face them.
//!
//! Pick-and-Lift: above the cube, down, close, carry the cube to the target.
//! Pick-and-Drag: grasp the stick in its middle, lift it, lay it radially on the table
//! beside the cube (which is beyond the gripper's reach), and sweep it round the base
//! axis so that the stick's side pushes the cube onto the target.

use crate::env::kinematics::{self as kin, down_at, gripper_yaw, JOINTS};
use crate::env::ur3::{state, Ur3Env, Ur3Task, CUBE_SIZE, STICK_HALF};
use crate::env::{cartesian, Env, Observation};
use common::config::ActionSpace;
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// Position gain, 1/s: the share of the position error removed per second.
const KP: f64 = 12.0;
/// Orientation gain, 1/s.
const KR: f64 = 10.0;
/// Speed caps of the commanded grasp-centre motion.
const V_MAX: f64 = 0.5;
const W_MAX: f64 = 3.0;
/// Damping of the least-squares inverse.
const DLS_LAMBDA: f64 = 0.03;
/// Approach height above a grasp point, m.
const HOVER: f64 = 0.08;
/// Grasp-centre height when grasping the 2 cm stick lying on the table (fingertips clear).
const STICK_GRASP_Z: f64 = 0.028;
/// The cube is grasped this far above its centre, so the palm clears its top.
const CUBE_GRASP_LIFT: f64 = 0.005;
/// Pick-and-Drag: radius of the stick's centre while sweeping, m.
const SWEEP_RADIUS: f64 = 0.42;
/// Pick-and-Drag: where the sweep starts, rad before the cube's azimuth.
const SWEEP_LEAD: f64 = 0.22;
/// Pick-and-Drag: sweep rate, rad per env step.
const SWEEP_RATE: f64 = 0.03;
/// Steps the gripper stays closed before moving, to let the grip settle.
const CLOSE_STEPS: u32 = 3;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Approach,
    Descend,
    Close,
    Carry,
    Lift,
    Transfer,
    Lower,
    Sweep,
}

/// The expert's memory within one episode; make a new one (or [`Expert::reset`]) per episode.
#[derive(Clone, Debug)]
pub struct Expert {
    task: Ur3Task,
    action_space: ActionSpace,
    phase: Phase,
    steps_in_phase: u32,
    /// Pick-and-Drag: the sweep's side (+1 counter-clockwise) and current azimuth.
    side: f64,
    sweep_phi: f64,
    sweep_end: f64,
    /// The grasp pose, fixed when the gripper starts closing.
    grasp: Vector3<f64>,
}

/// Reads the parts of the state vector the expert uses.
struct View<'a> {
    s: &'a [f32],
}

impl View<'_> {
    fn vec(&self, at: usize) -> Vector3<f64> {
        Vector3::new(
            self.s[at] as f64,
            self.s[at + 1] as f64,
            self.s[at + 2] as f64,
        )
    }
    /// Yaw of the x axis of the object whose block starts at `at` (quaternion after
    /// the position, stored x, y, z, w).
    fn yaw(&self, at: usize) -> f64 {
        let c = |k: usize| self.s[at + 3 + k] as f64;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(c(3), c(0), c(1), c(2)));
        let x = q * Vector3::x();
        x.y.atan2(x.x)
    }
    fn q(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.s[state::JOINT_POS + i] as f64)
    }
}

/// Wraps into [-pi, pi).
fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Of the angles `base + k * period`, the one nearest `current`.
fn nearest(base: f64, period: f64, current: f64) -> f64 {
    let k = ((current - base) / period).round();
    base + k * period
}

impl Expert {
    /// The expert for `task`, acting in `action_space`.
    pub fn new(task: Ur3Task, action_space: ActionSpace) -> Self {
        Self {
            task,
            action_space,
            phase: Phase::Approach,
            steps_in_phase: 0,
            side: 1.0,
            sweep_phi: 0.0,
            sweep_end: 0.0,
            grasp: Vector3::zeros(),
        }
    }

    /// Forgets the last episode.
    pub fn reset(&mut self) {
        *self = Self::new(self.task, self.action_space);
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.steps_in_phase = 0;
    }

    /// The action for this observation (its first `action_dim` values: 7 for joint
    /// velocities, 5 in the Cartesian mode).
    pub fn act(&mut self, obs: &Observation) -> [f32; 7] {
        self.steps_in_phase += 1;
        match self.task {
            Ur3Task::PickAndDrag => self.act_drag(obs),
            Ur3Task::PickAndLift => self.act_lift(obs),
        }
    }

    fn act_lift(&mut self, obs: &Observation) -> [f32; 7] {
        let v = View { s: &obs.state };
        let q = v.q();
        let tcp = kin::tcp_pose(&q);
        let cube = v.vec(state::CUBE);
        let target = v.vec(state::target(self.task));
        let current_yaw = gripper_yaw(&tcp.rotation);
        let grasped = obs.z[2] > 0.5;
        let yaw = nearest(v.yaw(state::CUBE), FRAC_PI_2, current_yaw);
        let hover = cube + Vector3::new(0.0, 0.0, HOVER);
        let grasp_point = cube + Vector3::new(0.0, 0.0, CUBE_GRASP_LIFT);
        match self.phase {
            Phase::Approach => {
                if (tcp.translation.vector - hover).norm() < 0.015
                    && (current_yaw - yaw).abs() < 0.1
                {
                    self.enter(Phase::Descend);
                }
                self.drive(&q, &hover, yaw, false)
            }
            Phase::Descend => {
                if (tcp.translation.vector - grasp_point).norm() < 0.006 {
                    self.grasp = grasp_point;
                    self.enter(Phase::Close);
                }
                self.drive(&q, &grasp_point, yaw, false)
            }
            Phase::Close => {
                if grasped && self.steps_in_phase >= CLOSE_STEPS {
                    self.enter(Phase::Carry);
                }
                self.drive(&q, &self.grasp, current_yaw, true)
            }
            _ => {
                // Put the cube's centre (not the grasp centre) on the target.
                let offset = cube - tcp.translation.vector;
                let goal = target - offset;
                self.drive(&q, &goal, current_yaw, true)
            }
        }
    }

    fn act_drag(&mut self, obs: &Observation) -> [f32; 7] {
        let v = View { s: &obs.state };
        let q = v.q();
        let tcp = kin::tcp_pose(&q);
        let p = tcp.translation.vector;
        let cube = v.vec(state::CUBE);
        let stick = v.vec(state::STICK);
        let target = v.vec(state::target(self.task));
        let current_yaw = gripper_yaw(&tcp.rotation);
        let grasped = obs.z[4] > 0.5;
        let stick_yaw = nearest(v.yaw(state::STICK) + FRAC_PI_2, PI, current_yaw);
        let grasp_point = Vector3::new(stick.x, stick.y, STICK_GRASP_Z);
        let hover = grasp_point + Vector3::new(0.0, 0.0, HOVER);
        let cube_phi = cube.y.atan2(cube.x);
        let target_phi = target.y.atan2(target.x);
        // Where the stick's centre should be at azimuth phi and height z, and the grasp
        // centre pose that puts it there (the stick hangs at a fixed offset in the grip).
        let stick_goal = |phi: f64, z: f64| {
            let centre = Vector3::new(SWEEP_RADIUS * phi.cos(), SWEEP_RADIUS * phi.sin(), z);
            let yaw = nearest(phi + FRAC_PI_2, PI, current_yaw);
            (centre - (stick - p), yaw)
        };
        let stick_z = STICK_HALF[2] as f64 + 0.015; // carried just above the table
        match self.phase {
            Phase::Approach => {
                if (p - hover).norm() < 0.015 && (current_yaw - stick_yaw).abs() < 0.1 {
                    self.enter(Phase::Descend);
                }
                self.drive(&q, &hover, stick_yaw, false)
            }
            Phase::Descend => {
                if (p - grasp_point).norm() < 0.006 {
                    self.grasp = grasp_point;
                    self.enter(Phase::Close);
                }
                self.drive(&q, &grasp_point, stick_yaw, false)
            }
            Phase::Close => {
                if grasped && self.steps_in_phase >= CLOSE_STEPS {
                    self.side = wrap(target_phi - cube_phi).signum();
                    self.sweep_phi = cube_phi - self.side * SWEEP_LEAD;
                    // Stop when the cube (pushed by the stick's side) sits on the target.
                    let reach = (CUBE_SIZE as f64 / 2.0 + STICK_HALF[1] as f64) / cube.xy().norm();
                    self.sweep_end = target_phi - self.side * reach;
                    self.enter(Phase::Lift);
                }
                self.drive(&q, &self.grasp, current_yaw, true)
            }
            Phase::Lift => {
                let up = Vector3::new(self.grasp.x, self.grasp.y, HOVER);
                if (p - up).norm() < 0.02 {
                    self.enter(Phase::Transfer);
                }
                self.drive(&q, &up, current_yaw, true)
            }
            Phase::Transfer => {
                let (goal, yaw) = stick_goal(self.sweep_phi, HOVER);
                if (p - goal).norm() < 0.015 && (current_yaw - yaw).abs() < 0.08 {
                    self.enter(Phase::Lower);
                }
                self.drive(&q, &goal, yaw, true)
            }
            Phase::Lower => {
                let (goal, yaw) = stick_goal(self.sweep_phi, stick_z);
                if (p - goal).norm() < 0.008 {
                    self.enter(Phase::Sweep);
                }
                self.drive(&q, &goal, yaw, true)
            }
            _ => {
                if self.side * wrap(self.sweep_end - self.sweep_phi) > 0.0 {
                    self.sweep_phi +=
                        self.side * SWEEP_RATE.min(wrap(self.sweep_end - self.sweep_phi).abs());
                }
                let (goal, yaw) = stick_goal(self.sweep_phi, stick_z);
                self.drive(&q, &goal, yaw, true)
            }
        }
    }
}

impl Expert {
    /// The action that moves the grasp centre towards `goal` with the fingers at `yaw`,
    /// pointing down: a proportional twist, capped; mapped to joint velocities by DLS, or
    /// given as the Cartesian action (whose controller keeps the gripper down itself).
    fn drive(&self, q: &[f64; 6], goal: &Vector3<f64>, yaw: f64, close: bool) -> [f32; 7] {
        let tcp = kin::tcp_pose(q);
        let mut v = (goal - tcp.translation.vector) * KP;
        if v.norm() > V_MAX {
            v *= V_MAX / v.norm();
        }
        let mut w = (down_at(yaw) * tcp.rotation.inverse()).scaled_axis() * KR;
        if w.norm() > W_MAX {
            w *= W_MAX / w.norm();
        }
        let mut action = [0.0f32; 7];
        match self.action_space {
            ActionSpace::JointVelocity => {
                let dq = kin::joint_velocities(q, v, w, DLS_LAMBDA, 1.0);
                for i in 0..6 {
                    action[i] = (dq[i] / JOINTS[i].max_speed) as f32;
                }
                action[6] = if close { 1.0 } else { -1.0 };
            }
            ActionSpace::Cartesian => {
                let a = cartesian::action(v, w.z, close);
                action[..a.len()].copy_from_slice(&a);
            }
        }
        action
    }
}

/// Summary of expert episodes, as `actor expert --json` prints it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExpertReport {
    pub task: &'static str,
    pub episodes: u32,
    pub success_rate: f64,
    pub failure_rate: f64,
    pub timeout_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
    /// Mean per-episode sum of each reward term, by name.
    pub mean_terms: std::collections::BTreeMap<&'static str, f64>,
    /// Seeds of the episodes that did not succeed.
    pub failed_seeds: Vec<u64>,
}

/// Runs `episodes` expert episodes from the seeds derived from `seed`.
pub fn evaluate(
    env: &mut Ur3Env,
    action_space: ActionSpace,
    seed: u64,
    episodes: u32,
) -> ExpertReport {
    let spec = env.spec().clone();
    let mut expert = Expert::new(env.task(), action_space);
    let (mut successes, mut failures, mut timeouts) = (0u32, 0u32, 0u32);
    let (mut ret, mut len) = (0.0f64, 0.0f64);
    let mut terms = vec![0.0f64; spec.term_names.len()];
    let mut failed_seeds = Vec::new();
    for e in 0..episodes {
        let episode_seed = common::seeds::episode_seed(seed, 0, e as u64);
        let mut obs = env.reset(episode_seed);
        expert.reset();
        loop {
            let step = env.step(&expert.act(&obs)[..spec.action_dim]);
            ret += step.reward as f64;
            for (k, t) in terms.iter_mut().enumerate() {
                *t += step.terms[k] as f64;
            }
            len += 1.0;
            obs = step.obs;
            match step.outcome {
                crate::env::Outcome::Running => continue,
                crate::env::Outcome::Success => successes += 1,
                crate::env::Outcome::Failure(_) => failures += 1,
                crate::env::Outcome::TimeOut => timeouts += 1,
            }
            if step.outcome != crate::env::Outcome::Success {
                failed_seeds.push(episode_seed);
            }
            break;
        }
    }
    let n = episodes.max(1) as f64;
    ExpertReport {
        task: spec.task.name(),
        episodes,
        success_rate: successes as f64 / n,
        failure_rate: failures as f64 / n,
        timeout_rate: timeouts as f64 / n,
        mean_return: ret / n,
        mean_length: len / n,
        mean_terms: spec
            .term_names
            .iter()
            .zip(terms)
            .map(|(name, t)| (*name, t / n))
            .collect(),
        failed_seeds,
    }
}
