//! UR3 kinematics and published data, in f64 nalgebra: the DH chain that the simulated
//! arm is built from, forward kinematics and the geometric Jacobian used by the expert.
//!
//! Sources: Universal Robots, "Parameters for calculations of kinematics and dynamics"
//! (UR3/CB3 DH table and centres of mass), and the `ur_description` package's
//! `config/ur3/default_kinematics.yaml`, `physical_parameters.yaml` and
//! `joint_limits.yaml`. The centres of mass below are in the DH frame of each link (UR's
//! table); `physical_parameters.yaml` lists the same points in the URDF link frames,
//! e.g. upper arm (-0.11365, 0, 0.1157) = (0.13 - 0.24365, 0, 0.1157).

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use std::f64::consts::{FRAC_PI_2, PI};

/// Standard DH parameters of the UR3, m and rad.
pub const DH_D: [f64; 6] = [0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819];
pub const DH_A: [f64; 6] = [0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0];
pub const DH_ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

/// Published data of one UR3 joint and the link after it.
#[derive(Clone, Copy, Debug)]
pub struct JointData {
    pub name: &'static str,
    /// Mass of the link after the joint, kg.
    pub mass: f64,
    /// Centre of mass in the link's DH frame, m.
    pub com: [f64; 3],
    /// Torque limit of the joint motor, N m.
    pub max_effort: f64,
    /// Speed limit, rad/s (180 or 360 deg/s).
    pub max_speed: f64,
    /// Position limit +-, rad; `None` for wrist 3 (infinite rotation).
    pub limit: Option<f64>,
    /// Collision capsule radius of the link, m (R: close to the UR3's tube sizes).
    pub radius: f64,
}

const DEG180: f64 = PI;
const DEG360: f64 = 2.0 * PI;

pub const JOINTS: [JointData; 6] = [
    JointData {
        name: "shoulder_pan",
        mass: 2.0,
        com: [0.0, -0.02, 0.0],
        max_effort: 56.0,
        max_speed: DEG180,
        limit: Some(DEG360),
        radius: 0.045,
    },
    JointData {
        name: "shoulder_lift",
        mass: 3.42,
        com: [0.13, 0.0, 0.1157],
        max_effort: 56.0,
        max_speed: DEG180,
        limit: Some(DEG360),
        radius: 0.04,
    },
    JointData {
        name: "elbow",
        mass: 1.26,
        com: [0.05, 0.0, 0.0238],
        max_effort: 28.0,
        max_speed: DEG180,
        limit: Some(DEG180),
        radius: 0.035,
    },
    JointData {
        name: "wrist_1",
        mass: 0.8,
        com: [0.0, 0.0, 0.01],
        max_effort: 12.0,
        max_speed: DEG360,
        limit: Some(DEG360),
        radius: 0.032,
    },
    JointData {
        name: "wrist_2",
        mass: 0.8,
        com: [0.0, 0.0, 0.01],
        max_effort: 12.0,
        max_speed: DEG360,
        limit: Some(DEG360),
        radius: 0.032,
    },
    JointData {
        name: "wrist_3",
        mass: 0.35,
        com: [0.0, 0.0, -0.02],
        max_effort: 12.0,
        max_speed: DEG360,
        limit: None,
        radius: 0.032,
    },
];

/// Base cylinder radius, m (the base is fixed: no mass).
pub const BASE_RADIUS: f64 = 0.075;

/// Distance along the flange axis (z6) from the flange to the grasp centre between the
/// finger pads (R: set by our gripper geometry, see `ur3::gripper`).
pub const TCP_OFFSET: f64 = 0.055;

/// Home configuration: the arm upright over the table, gripper pointing down.
pub const HOME: [f64; 6] = [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0];

/// World pose of the DH base frame: on the table top, turned by pi about z so that the
/// arm's workspace at `HOME` lies towards +x.
pub fn base_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI),
    )
}

/// The fixed part of DH link `i`: `Tz(d) Tx(a) Rx(alpha)` (applied after `Rz(theta)`).
pub fn dh_fixed(i: usize) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(DH_A[i], 0.0, DH_D[i]),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), DH_ALPHA[i]),
    )
}

/// World poses of DH frames 0..=6 (frame 0 is the base, frame 6 the flange).
pub fn frames(q: &[f64; 6]) -> [Isometry3<f64>; 7] {
    let mut out = [base_pose(); 7];
    for i in 0..6 {
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]);
        out[i + 1] = out[i] * Isometry3::from_parts(Translation3::identity(), rz) * dh_fixed(i);
    }
    out
}

/// World pose of the grasp centre (flange frame moved by [`TCP_OFFSET`] along z6).
pub fn tcp_pose(q: &[f64; 6]) -> Isometry3<f64> {
    frames(q)[6] * Translation3::new(0.0, 0.0, TCP_OFFSET)
}

/// Geometric Jacobian of the grasp centre in world coordinates: rows 0..3 linear
/// velocity, rows 3..6 angular velocity, one column per joint.
pub fn jacobian(q: &[f64; 6]) -> Matrix6<f64> {
    let f = frames(q);
    let p = tcp_pose(q).translation.vector;
    let mut j = Matrix6::zeros();
    for (i, frame) in f.iter().take(6).enumerate() {
        let z = frame.rotation * Vector3::z();
        let o = frame.translation.vector;
        let lin = z.cross(&(p - o));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    j
}

/// Joint velocities that move the grasp centre with the spatial velocity `twist`
/// (linear; angular), by damped least squares: `J^T (J J^T + lambda^2 I)^-1 twist`.
pub fn dls_velocities(q: &[f64; 6], twist: &Vector6<f64>, lambda: f64) -> Vector6<f64> {
    let j = jacobian(q);
    let jjt = j * j.transpose() + Matrix6::identity() * (lambda * lambda);
    let y = jjt.lu().solve(twist).unwrap_or_else(Vector6::zeros);
    j.transpose() * y
}

/// The grasp-centre orientation pointing down with the finger axis (y6) at `yaw`.
pub fn down_at(yaw: f64) -> UnitQuaternion<f64> {
    // yaw 0: y6 = +x, z6 = -z, x6 = y6 x z6 = +y.
    let r0 = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, //
        0.0, 0.0, -1.0,
    ));
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_rotation_matrix(&r0)
}

/// The yaw of the finger axis y6 in the world's xy-plane.
pub fn gripper_yaw(r: &UnitQuaternion<f64>) -> f64 {
    let y6 = r * Vector3::y();
    y6.y.atan2(y6.x)
}

/// The arm's joint velocities (rad/s) that give the grasp centre the linear velocity `v`
/// and the angular velocity `w`, each joint capped at `speed_fraction` of its limit.
pub fn joint_velocities(
    q: &[f64; 6],
    v: Vector3<f64>,
    w: Vector3<f64>,
    lambda: f64,
    speed_fraction: f64,
) -> [f64; 6] {
    let twist = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
    let dq = dls_velocities(q, &twist, lambda);
    std::array::from_fn(|i| {
        let cap = JOINTS[i].max_speed * speed_fraction;
        dq[i].clamp(-cap, cap)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn home_pose_points_down_in_front() {
        let t = tcp_pose(&HOME);
        let flange = frames(&HOME)[6].translation.vector;
        // At HOME the forearm is horizontal and the wrist points down, so by hand:
        // x = -a3 + d5, y = d4, z = d1 - a2 - d6 (after the base's half turn).
        let by_hand = Vector3::new(-DH_A[2] + DH_D[4], DH_D[3], DH_D[0] - DH_A[1] - DH_D[5]);
        assert!((flange - by_hand).norm() < 1e-12, "{flange}");
        let down = t.rotation * Vector3::z();
        assert!((down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        assert!((t.translation.vector.z - (by_hand.z - TCP_OFFSET)).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = [0.3, -1.2, 1.4, -1.9, -1.4, 0.7];
        let j = jacobian(&q);
        let h = 1e-6;
        for i in 0..6 {
            let mut qp = q;
            qp[i] += h;
            let dp = (tcp_pose(&qp).translation.vector - tcp_pose(&q).translation.vector) / h;
            let dr = (tcp_pose(&qp).rotation * tcp_pose(&q).rotation.inverse()).scaled_axis() / h;
            for r in 0..3 {
                assert!((j[(r, i)] - dp[r]).abs() < 1e-5, "lin {r},{i}");
                assert!((j[(r + 3, i)] - dr[r]).abs() < 1e-5, "ang {r},{i}");
            }
        }
    }

    #[test]
    fn dls_moves_the_tcp_as_asked() {
        let q = [0.1, -1.3, 1.5, -1.8, -1.5, 0.2];
        let twist = Vector6::new(0.05, -0.02, 0.03, 0.0, 0.0, 0.1);
        let dq = dls_velocities(&q, &twist, 1e-4);
        let achieved = jacobian(&q) * dq;
        assert!((achieved - twist).norm() < 1e-5);
    }
}
