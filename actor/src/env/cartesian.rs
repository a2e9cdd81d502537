//! The Cartesian action mode of the UR3 tasks (R, not the paper's: `env.action_space =
//! "cartesian"`): the policy commands the grasp centre's velocity, its yaw rate and the
//! gripper, as the OpenAI Fetch tasks act, and damped-least-squares inverse kinematics on
//! the arm's Jacobian turns that into the joint velocity commands the servos track. The
//! same controller keeps the gripper pointing down, and the commanded motion stops at the
//! faces of a workspace box around the task's objects.

use super::kinematics::{self as kin};
use super::ur3_task::Ur3Task;
use nalgebra::Vector3;

/// Values per action: grasp-centre velocity x, y, z, yaw rate, gripper (> 0 close).
pub const ACTION_DIM: usize = 5;
/// Grasp-centre speed per axis at |a| = 1, m/s (R: the expert's speed cap).
pub const SPEED: f64 = 0.5;
/// Yaw rate at |a| = 1, rad/s (R).
pub const YAW_RATE: f64 = 2.0;
/// Gain of the correction that keeps the gripper pointing down, 1/s (R: the expert's).
pub const TILT_GAIN: f64 = 10.0;
/// Damping of the least-squares inverse (R: the expert's).
pub const DLS_LAMBDA: f64 = 0.03;

/// The box the grasp centre is kept in (R), world coordinates, m: the reset ranges of the
/// task's objects and targets with a margin; the floor keeps the fingertips off the table.
pub fn workspace(task: Ur3Task) -> ([f64; 3], [f64; 3]) {
    match task {
        Ur3Task::PickAndDrag => ([0.10, -0.36, 0.02], [0.48, 0.36, 0.26]),
        Ur3Task::PickAndLift => ([0.18, -0.24, 0.025], [0.46, 0.24, 0.26]),
    }
}

/// Joint velocity commands (rad/s) for the Cartesian `action` at joint angles `q`, with
/// one control period of `dt` s and joints capped at `speed_fraction` of their limits.
pub fn joint_velocities(
    task: Ur3Task,
    q: &[f64; 6],
    action: &[f32],
    dt: f64,
    speed_fraction: f64,
) -> [f32; 6] {
    let a = |i: usize| action[i].clamp(-1.0, 1.0) as f64;
    let tcp = kin::tcp_pose(q);
    let p = tcp.translation.vector;
    let v = within(
        workspace(task),
        p,
        Vector3::new(a(0), a(1), a(2)) * SPEED,
        dt,
    );
    let yaw = kin::gripper_yaw(&tcp.rotation);
    let mut w = (kin::down_at(yaw) * tcp.rotation.inverse()).scaled_axis() * TILT_GAIN;
    w.z += a(3) * YAW_RATE;
    kin::joint_velocities(q, v, w, DLS_LAMBDA, speed_fraction).map(|x| x as f32)
}

/// The velocity `v` at position `p`, stopped at the faces of the box `(low, high)` within
/// one period `dt` (and moving back in from outside, at most at [`SPEED`]).
fn within(
    (low, high): ([f64; 3], [f64; 3]),
    p: Vector3<f64>,
    v: Vector3<f64>,
    dt: f64,
) -> Vector3<f64> {
    Vector3::from_fn(|i, _| {
        v[i].clamp((low[i] - p[i]) / dt, (high[i] - p[i]) / dt)
            .clamp(-SPEED, SPEED)
    })
}

/// The Cartesian action that asks for grasp-centre velocity `v` and yaw rate `yaw_rate`
/// (clamped to the action range), with the gripper closed if `close`.
pub fn action(v: Vector3<f64>, yaw_rate: f64, close: bool) -> [f32; ACTION_DIM] {
    let scaled = |x: f64, unit: f64| (x / unit).clamp(-1.0, 1.0) as f32;
    [
        scaled(v.x, SPEED),
        scaled(v.y, SPEED),
        scaled(v.z, SPEED),
        scaled(yaw_rate, YAW_RATE),
        if close { 1.0 } else { -1.0 },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_commanded_velocity_is_what_the_grasp_centre_gets() {
        // In the middle of the workspace, pointing down: a pure x velocity and a yaw rate.
        let q = kin::HOME;
        let a = [0.4, 0.0, -0.2, 0.5, 1.0];
        let dq = joint_velocities(Ur3Task::PickAndLift, &q, &a, 0.05, 1.0);
        let dq = nalgebra::Vector6::from_iterator(dq.iter().map(|&x| x as f64));
        let twist = kin::jacobian(&q) * dq;
        let want = [0.4 * SPEED, 0.0, -0.2 * SPEED, 0.0, 0.0, 0.5 * YAW_RATE];
        for (i, w) in want.iter().enumerate() {
            assert!(
                (twist[i] - w).abs() < 0.01,
                "twist {i}: {} vs {w}",
                twist[i]
            );
        }
        let round_trip = action(Vector3::new(0.1, -0.2, 0.3), -1.0, false);
        assert_eq!(round_trip, [0.2, -0.4, 0.6, -0.5, -1.0]);
    }

    #[test]
    fn motion_stops_at_the_workspace_faces() {
        let bounds = ([0.0, 0.0, 0.1], [1.0, 1.0, 1.0]);
        let v = Vector3::new(0.3, -0.3, -0.5);
        // 1 cm above the floor, 50 ms: at most 0.2 m/s down; x free; y stops at its face.
        let got = within(bounds, Vector3::new(0.5, 0.0, 0.11), v, 0.05);
        assert!((got - Vector3::new(0.3, 0.0, -0.2)).norm() < 1e-12, "{got}");
        // Below the floor: back up, capped at SPEED.
        let got = within(bounds, Vector3::new(0.5, 0.5, 0.0), v, 0.05);
        assert!((got.z - SPEED).abs() < 1e-12, "{got}");
    }
}
