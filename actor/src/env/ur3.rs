//! Pick-and-Lift and Pick-and-Drag: a UR3 with a two-finger gripper on a table, simulated
//! with rapier3d (`docs/environments.md`, appendix C-E of the paper).
//!
//! The arm and the fingers are one rapier multibody (reduced coordinates; impulse joints
//! sag under this chain, `rapier-notes.md`). Each arm joint follows the commanded velocity
//! like a UR's `speedj`: the command is integrated into a reference angle every substep and
//! a position-plus-velocity motor, torque-capped at the joint's max effort, tracks it. The
//! fingers are force-limited prismatic joints coupled 1:1. Touch sensors on the finger
//! pads and the target's detection sensor are rapier sensor colliders.
//!
//! Every choice the paper leaves open is a named constant below (marked R) or a field of
//! [`EnvConfig`]. Z is up; the table top is z = 0; the robot base stands at the origin and
//! works towards +x.

use super::kinematics::{self as kin, JOINTS, TCP_OFFSET};
pub use super::ur3_task::Ur3Task;
use super::{cartesian, Env, EnvSpec, Failure, Observation, Outcome, Step, MAX_TERMS};
use ::nalgebra::Isometry3;
use common::config::{ActionSpace, EnvConfig};
use common::{Rng, Transition};
use rapier3d::prelude::*;
use std::f32::consts::PI;

// ---- scene constants (R) ----
/// Table: a fixed box whose top is z = 0; half extents and centre, m.
pub const TABLE_HALF: [f32; 3] = [0.55, 0.75, 0.025];
pub const TABLE_CENTER: [f32; 3] = [0.3, 0.0, -0.025];
/// Friction of the table; combined with `Min`, so objects slide on it at this value.
pub const TABLE_FRICTION: f32 = 0.4;
/// Cube edge, m, and mass, kg (R: 5 cm, 0.1 kg).
pub const CUBE_SIZE: f32 = 0.05;
pub const CUBE_MASS: f32 = 0.1;
/// Stick: 30 cm x 2 cm x 2 cm, 0.05 kg (R).
pub const STICK_HALF: [f32; 3] = [0.15, 0.01, 0.01];
pub const STICK_MASS: f32 = 0.05;
/// Friction of the fingers, cube and stick (`rapier-notes.md`: 1.0 holds the grasp).
pub const GRIP_FRICTION: f32 = 1.0;
/// Radius of the target's detection sensor (a ball), m: the task succeeds when the cube
/// touches it, i.e. the cube centre is within about 4 cm of the target point.
pub const TARGET_RADIUS: f32 = 0.015;

// ---- gripper geometry (R), in the flange frame (z6 out of the flange) ----
/// Palm box half extents and centre on z6; its mass, kg.
pub const PALM_HALF: [f32; 3] = [0.02, 0.05, 0.015];
pub const PALM_Z: f32 = 0.015;
pub const PALM_MASS: f32 = 0.3;
/// Finger box half extents (x6 width, y6 thickness, z6 length) and mass per finger.
pub const FINGER_HALF: [f32; 3] = [0.012, 0.008, 0.025];
pub const FINGER_MASS: f32 = 0.05;
/// Finger joint travel: half the gap between the pads, m (open = 9 cm gap).
pub const FINGER_OPEN: f32 = 0.045;
pub const FINGER_CLOSED: f32 = 0.002;
/// The pad touch sensor reaches this far into the gap, m.
pub const PAD_SENSOR_DEPTH: f32 = 0.002;

// ---- control (R) ----
/// Arm motor stiffness and damping (acceleration-based model), see the module docs.
pub const ARM_STIFFNESS: f32 = 1.0e4;
pub const ARM_DAMPING: f32 = 3.0e3;
/// The integrated reference may lead the measured angle by at most this much (anti wind-up).
pub const REFERENCE_BAND: f32 = 0.025;
/// Finger position motor gains (acceleration-based); the force cap is `finger_force`.
pub const FINGER_STIFFNESS: f32 = 2.0e3;
pub const FINGER_DAMPING: f32 = 1.0e2;

// ---- task rules (R) ----
/// Pick-and-Lift fails by pushing when the cube moved this far (horizontally) from its
/// start while neither pad touches it.
pub const PUSH_LIMIT: f32 = 0.03;
/// The cube has fallen under the table when its centre is this far below the top.
pub const FALL_DEPTH: f32 = 0.05;
/// The paper's T_max in r_success = T_max - step(t).
pub const T_MAX: f32 = 100.0;
/// Reset noise on each arm joint around [`kin::HOME`], rad.
pub const HOME_NOISE: f64 = 0.05;

/// Reset ranges (R), polar about the base axis: radius r, m, and azimuth phi, rad.
pub mod ranges {
    /// Pick-and-Lift cube: on the table in front of the robot, yaw in +-pi/4.
    pub const LIFT_CUBE_R: (f64, f64) = (0.28, 0.40);
    pub const LIFT_CUBE_PHI: (f64, f64) = (-0.4, 0.4);
    pub const CUBE_YAW: (f64, f64) = (-0.785, 0.785);
    /// Pick-and-Lift target: in the air, at least `LIFT_MIN_SEPARATION` from the cube.
    pub const LIFT_TARGET_R: (f64, f64) = (0.25, 0.40);
    pub const LIFT_TARGET_PHI: (f64, f64) = (-0.5, 0.5);
    pub const LIFT_TARGET_Z: (f64, f64) = (0.10, 0.20);
    pub const LIFT_MIN_SEPARATION: f64 = 0.10;
    /// Pick-and-Drag cube: beyond the gripper's reach at table height (~0.45 m).
    pub const DRAG_CUBE_R: (f64, f64) = (0.49, 0.52);
    pub const DRAG_CUBE_PHI: (f64, f64) = (-0.3, 0.3);
    pub const DRAG_CUBE_YAW: (f64, f64) = (-0.2, 0.2);
    /// Pick-and-Drag target: on the table at the cube's radius, this far round the base
    /// (either side), so the cube must be swept there with the stick.
    pub const DRAG_TARGET_DPHI: (f64, f64) = (0.30, 0.40);
    /// Pick-and-Drag stick: lying roughly radially, on the far side from the target.
    pub const DRAG_STICK_R: (f64, f64) = (0.28, 0.34);
    pub const DRAG_STICK_DPHI: (f64, f64) = (0.45, 0.60);
    pub const DRAG_STICK_YAW: (f64, f64) = (-0.25, 0.25);
}

/// Offsets into the state vector (appendix C.1.1): robot 29, cube 13, [stick 13,] target 13,
/// then, with `env.time_feature`, the remaining time (1 entry). Each object block is
/// position 3, quaternion (x, y, z, w) 4, linear and angular velocity 3 + 3.
pub mod state {
    use super::Ur3Task;

    pub const JOINT_POS: usize = 0;
    pub const JOINT_VEL: usize = 6;
    pub const EE_POS: usize = 12;
    pub const EE_QUAT: usize = 15;
    pub const EE_LINVEL: usize = 19;
    pub const EE_ANGVEL: usize = 22;
    pub const FINGER_POS: usize = 25;
    pub const FINGER_VEL: usize = 27;
    pub const ROBOT: usize = 29;
    pub const OBJECT: usize = 13;
    pub const CUBE: usize = ROBOT;
    /// Pick-and-Drag only.
    pub const STICK: usize = ROBOT + OBJECT;
    /// The target block follows the objects.
    pub fn target(task: Ur3Task) -> usize {
        match task {
            Ur3Task::PickAndDrag => STICK + OBJECT,
            Ur3Task::PickAndLift => CUBE + OBJECT,
        }
    }
    /// The paper's state size of `task` (without the time feature).
    pub fn paper_dim(task: Ur3Task) -> usize {
        target(task) + OBJECT
    }
}

/// Where each reward term is in a step's `terms`, by name: [`LIFT_TERMS`] and
/// [`DRAG_TERMS`] list the names in this order (a unit test holds them together).
pub mod term {
    pub const REACHING: usize = 0;
    pub const FINGERS: usize = 1;
    pub const GRASPING: usize = 2;
    /// Pick-and-Lift: r_moving (cube to target) and r_success.
    pub const LIFT_MOVING: usize = 3;
    pub const LIFT_SUCCESS: usize = 4;
    /// Pick-and-Drag: r_moving of the stick to the cube and of the cube to the target, r_success.
    pub const DRAG_MOVING_STICK_CUBE: usize = 3;
    pub const DRAG_MOVING_CUBE_TARGET: usize = 4;
    pub const DRAG_SUCCESS: usize = 5;
}

/// Names of the reward terms, in order.
/// The paper's r_success is `success_bonus` here: `success` is the episode's outcome flag.
pub const LIFT_TERMS: &[&str] = &["reaching", "fingers", "grasping", "moving", "success_bonus"];
pub const DRAG_TERMS: &[&str] = &[
    "reaching",
    "fingers",
    "grasping",
    "moving_stick_cube",
    "moving_cube_target",
    "success_bonus",
];

// Collision groups: arm links, gripper (palm and fingers), objects, table, sensors.
const G_ARM: Group = Group::GROUP_1;
const G_GRIPPER: Group = Group::GROUP_2;
const G_OBJECT: Group = Group::GROUP_3;
const G_TABLE: Group = Group::GROUP_4;
const G_SENSOR: Group = Group::GROUP_5;

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

/// The randomized initial layout of an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub q0: [f64; 6],
    /// Cube centre on the table and yaw.
    pub cube: [f64; 3],
    pub cube_yaw: f64,
    /// Stick centre and yaw (Pick-and-Drag only).
    pub stick: Option<([f64; 3], f64)>,
    pub target: [f64; 3],
}

fn polar(r: f64, phi: f64, z: f64) -> [f64; 3] {
    [r * phi.cos(), r * phi.sin(), z]
}

impl Layout {
    /// Draws a layout for `task` from the documented [`ranges`].
    pub fn sample(task: Ur3Task, rng: &mut Rng) -> Layout {
        use ranges::*;
        let mut q0 = kin::HOME;
        for q in &mut q0 {
            *q += rng.range(-HOME_NOISE, HOME_NOISE);
        }
        let half = CUBE_SIZE as f64 / 2.0;
        match task {
            Ur3Task::PickAndDrag => {
                let r = rng.range(DRAG_CUBE_R.0, DRAG_CUBE_R.1);
                let phi = rng.range(DRAG_CUBE_PHI.0, DRAG_CUBE_PHI.1);
                let side = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
                let dphi = rng.range(DRAG_TARGET_DPHI.0, DRAG_TARGET_DPHI.1);
                let stick_r = rng.range(DRAG_STICK_R.0, DRAG_STICK_R.1);
                let stick_phi = phi - side * rng.range(DRAG_STICK_DPHI.0, DRAG_STICK_DPHI.1);
                let stick_yaw = stick_phi + rng.range(DRAG_STICK_YAW.0, DRAG_STICK_YAW.1);
                Layout {
                    q0,
                    cube: polar(r, phi, half),
                    cube_yaw: phi + rng.range(DRAG_CUBE_YAW.0, DRAG_CUBE_YAW.1),
                    stick: Some((polar(stick_r, stick_phi, STICK_HALF[2] as f64), stick_yaw)),
                    target: polar(r, phi + side * dphi, half),
                }
            }
            Ur3Task::PickAndLift => {
                let cube = polar(
                    rng.range(LIFT_CUBE_R.0, LIFT_CUBE_R.1),
                    rng.range(LIFT_CUBE_PHI.0, LIFT_CUBE_PHI.1),
                    half,
                );
                let cube_yaw = rng.range(CUBE_YAW.0, CUBE_YAW.1);
                let target = loop {
                    let t = polar(
                        rng.range(LIFT_TARGET_R.0, LIFT_TARGET_R.1),
                        rng.range(LIFT_TARGET_PHI.0, LIFT_TARGET_PHI.1),
                        rng.range(LIFT_TARGET_Z.0, LIFT_TARGET_Z.1),
                    );
                    if (t[0] - cube[0]).hypot(t[1] - cube[1]) >= LIFT_MIN_SEPARATION {
                        break t;
                    }
                };
                Layout {
                    q0,
                    cube,
                    cube_yaw,
                    stick: None,
                    target,
                }
            }
        }
    }
}

fn v3(p: [f64; 3]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32, p[2] as f32)
}

fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.coords; // i, j, k, w
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32).normalize(),
    )
}

fn yaw_pose(p: [f64; 3], yaw: f64) -> Pose {
    Pose::from_parts(v3(p), Rotation::from_rotation_z(yaw as f32))
}

/// Rotation taking a joint's free axis (X in rapier) onto the DH joint axis (z).
fn x_to_z() -> Rotation {
    Rotation::from_rotation_y(-PI / 2.0)
}

/// The simulated scene of one episode: rebuilt at every reset, so an episode depends on
/// its seed alone.
pub struct Scene {
    pub world: PhysicsWorld,
    /// The multibody's link id of each arm joint, then of the two fingers.
    arm_links: [usize; 6],
    finger_links: [usize; 2],
    root_joint: MultibodyJointHandle,
    pub link_bodies: [RigidBodyHandle; 7],
    pub finger_bodies: [RigidBodyHandle; 2],
    pub pad_sensors: [ColliderHandle; 2],
    pub table: ColliderHandle,
    pub cube: (RigidBodyHandle, ColliderHandle),
    pub stick: Option<(RigidBodyHandle, ColliderHandle)>,
    pub target: ColliderHandle,
    pub target_pos: Vector,
    reference: [f32; 6],
}

/// A physics world with the env's gravity, substep and solver settings.
fn new_world(cfg: &EnvConfig) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    let ip = &mut world.integration_parameters;
    ip.dt = cfg.control_dt / cfg.substeps as f32;
    ip.num_solver_iterations = cfg.solver_iterations as usize;
    ip.friction_in_bias_pass = true;

    world
}

/// The fixed table and, on it, the target sensor: (table, target, its position).
fn add_table_and_target(
    world: &mut PhysicsWorld,
    layout: &Layout,
) -> (ColliderHandle, ColliderHandle, Vector) {
    // Table and target.
    let table_body = world.insert_body(RigidBodyBuilder::fixed());
    let table = world.insert_collider(
        ColliderBuilder::cuboid(TABLE_HALF[0], TABLE_HALF[1], TABLE_HALF[2])
            .translation(Vector::from_array(TABLE_CENTER))
            .friction(TABLE_FRICTION)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(groups(G_TABLE, G_ARM | G_GRIPPER | G_OBJECT)),
        Some(table_body),
    );
    let target_pos = v3(layout.target);
    let target = world.insert_collider(
        ColliderBuilder::ball(TARGET_RADIUS)
            .translation(target_pos)
            .sensor(true)
            .active_events(ActiveEvents::COLLISION_EVENTS)
            .collision_groups(groups(G_SENSOR, G_OBJECT)),
        Some(table_body),
    );

    (table, target, target_pos)
}

/// The cube and, for Pick-and-Drag, the stick.
fn add_objects(
    world: &mut PhysicsWorld,
    layout: &Layout,
) -> (
    (RigidBodyHandle, ColliderHandle),
    Option<(RigidBodyHandle, ColliderHandle)>,
) {
    // Objects.
    let half = CUBE_SIZE / 2.0;
    let cube = world.insert(
        RigidBodyBuilder::dynamic()
            .pose(yaw_pose(layout.cube, layout.cube_yaw))
            .can_sleep(false),
        ColliderBuilder::cuboid(half, half, half)
            .mass(CUBE_MASS)
            .friction(GRIP_FRICTION)
            .collision_groups(groups(G_OBJECT, Group::ALL)),
    );
    let stick = layout.stick.map(|(p, yaw)| {
        world.insert(
            RigidBodyBuilder::dynamic()
                .pose(yaw_pose(p, yaw))
                .can_sleep(false),
            ColliderBuilder::cuboid(STICK_HALF[0], STICK_HALF[1], STICK_HALF[2])
                .mass(STICK_MASS)
                .friction(GRIP_FRICTION)
                .collision_groups(groups(G_OBJECT, Group::ALL)),
        )
    });

    (cube, stick)
}

/// The arm: a fixed base, then one body per DH link at its pose in `frames`, each on a
/// motorized revolute multibody joint; the bodies (base first) and the joints.
fn add_arm(
    world: &mut PhysicsWorld,
    frames: &[::nalgebra::Isometry3<f64>; 7],
) -> ([RigidBodyHandle; 7], Vec<MultibodyJointHandle>) {
    // Arm: a fixed base, then one body per DH link placed at its pose for q0.
    let base = world.insert_body(RigidBodyBuilder::fixed().pose(pose_of(&frames[0])));
    world.insert_collider(
        ColliderBuilder::cylinder(0.05, kin::BASE_RADIUS as f32)
            .rotation(Vector::new(PI / 2.0, 0.0, 0.0))
            .translation(Vector::new(0.0, 0.0, 0.05))
            .density(0.0)
            .collision_groups(groups(G_ARM, G_OBJECT)),
        Some(base),
    );
    let mut link_bodies = [base; 7];
    let mut joint_handles = Vec::with_capacity(8);
    for (i, data) in JOINTS.iter().enumerate() {
        let fixed = kin::dh_fixed(i);
        let prev_origin = fixed.inverse() * ::nalgebra::Point3::origin();
        let seg = (fixed.translation.vector).norm() as f32;
        let m = data.mass as f32;
        let r = data.radius as f32;
        let inertia = m * (seg * seg / 12.0 + r * r / 4.0);
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(pose_of(&frames[i + 1]))
                .additional_mass_properties(MassProperties::new(
                    v3(data.com),
                    m,
                    Vector::splat(inertia),
                ))
                .can_sleep(false),
        );
        // The shoulder's capsule starts at the table top: it must not collide with it.
        let filter = if i == 0 { G_OBJECT } else { G_OBJECT | G_TABLE };
        world.insert_collider(
            ColliderBuilder::capsule_from_endpoints(
                Vector::ZERO,
                v3([prev_origin.x, prev_origin.y, prev_origin.z]),
                r,
            )
            .density(0.0)
            .collision_groups(groups(G_ARM, filter)),
            Some(body),
        );
        let frame2 = pose_of(&fixed.inverse()) * Pose::from_rotation(x_to_z());
        let mut joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(Pose::from_rotation(x_to_z()))
            .local_frame2(frame2)
            .contacts_enabled(false)
            .motor_max_force(JointAxis::AngX, data.max_effort as f32)
            .set_motor(JointAxis::AngX, 0.0, 0.0, ARM_STIFFNESS, ARM_DAMPING);
        if let Some(limit) = data.limit {
            joint = joint.limits(JointAxis::AngX, [-limit as f32, limit as f32]);
        }
        let h = world
            .insert_multibody_joint(link_bodies[i], body, joint.build())
            .expect("a chain link attaches to its parent");
        joint_handles.push(h);
        link_bodies[i + 1] = body;
    }

    (link_bodies, joint_handles)
}

/// The gripper on the `flange` body at `flange_pose`: the palm and two fingers on
/// prismatic joints (appended to `joint_handles`) with their pad sensors.
fn add_gripper(
    world: &mut PhysicsWorld,
    cfg: &EnvConfig,
    flange: RigidBodyHandle,
    flange_pose: &::nalgebra::Isometry3<f64>,
    joint_handles: &mut Vec<MultibodyJointHandle>,
) -> ([RigidBodyHandle; 2], [ColliderHandle; 2]) {
    // Gripper: the palm on the flange body, two fingers on prismatic joints along +-y6.
    world.insert_collider(
        ColliderBuilder::cuboid(PALM_HALF[0], PALM_HALF[1], PALM_HALF[2])
            .translation(Vector::new(0.0, 0.0, PALM_Z))
            .mass(PALM_MASS)
            .friction(GRIP_FRICTION)
            .collision_groups(groups(G_GRIPPER, G_OBJECT | G_TABLE)),
        Some(flange),
    );
    let mut finger_bodies = [flange; 2];
    let mut pad_sensors = Vec::with_capacity(2);
    let finger_pose0 = flange_pose * ::nalgebra::Translation3::new(0.0, 0.0, TCP_OFFSET);
    for (k, side) in [1.0f32, -1.0].into_iter().enumerate() {
        let axis_rot = Rotation::from_rotation_z(side * PI / 2.0); // X -> +-y6
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(pose_of(&finger_pose0).prepend_translation(Vector::new(
                    0.0,
                    side * FINGER_OPEN,
                    0.0,
                )))
                .can_sleep(false),
        );
        world.insert_collider(
            ColliderBuilder::cuboid(FINGER_HALF[0], FINGER_HALF[1], FINGER_HALF[2])
                .translation(Vector::new(0.0, side * FINGER_HALF[1], 0.0))
                .mass(FINGER_MASS)
                .friction(GRIP_FRICTION)
                .collision_groups(groups(G_GRIPPER, G_OBJECT | G_TABLE)),
            Some(body),
        );
        pad_sensors.push(
            world.insert_collider(
                ColliderBuilder::cuboid(
                    FINGER_HALF[0] * 0.9,
                    PAD_SENSOR_DEPTH,
                    FINGER_HALF[2] * 0.9,
                )
                .sensor(true)
                .density(0.0)
                .active_events(ActiveEvents::COLLISION_EVENTS)
                .collision_groups(groups(G_SENSOR, G_OBJECT)),
                Some(body),
            ),
        );
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_PRISMATIC_AXES)
            .local_frame1(Pose::from_parts(
                Vector::new(0.0, 0.0, TCP_OFFSET as f32),
                axis_rot,
            ))
            .local_frame2(Pose::from_rotation(axis_rot))
            .contacts_enabled(false)
            .limits(JointAxis::LinX, [FINGER_CLOSED, FINGER_OPEN])
            .motor_max_force(JointAxis::LinX, cfg.finger_force)
            .set_motor(
                JointAxis::LinX,
                FINGER_OPEN,
                0.0,
                FINGER_STIFFNESS,
                FINGER_DAMPING,
            );
        let h = world
            .insert_multibody_joint(flange, body, joint.build())
            .expect("a finger attaches to the flange");
        joint_handles.push(h);
        finger_bodies[k] = body;
    }

    (finger_bodies, [pad_sensors[0], pad_sensors[1]])
}

impl Scene {
    /// The scene of `layout`: table, target sensor, objects, the arm as one multibody and
    /// the coupled gripper, the arm at `layout.q0`.
    pub fn build(cfg: &EnvConfig, layout: &Layout) -> Scene {
        let mut world = new_world(cfg);
        let (table, target, target_pos) = add_table_and_target(&mut world, layout);
        let (cube, stick) = add_objects(&mut world, layout);
        let frames = kin::frames(&layout.q0);
        let (link_bodies, mut joint_handles) = add_arm(&mut world, &frames);
        let (finger_bodies, pad_sensors) = add_gripper(
            &mut world,
            cfg,
            link_bodies[6],
            &frames[6],
            &mut joint_handles,
        );
        let link_id = |world: &PhysicsWorld, h: MultibodyJointHandle| {
            world.multibody_joints.get(h).expect("joint exists").1
        };
        let arm_links = std::array::from_fn(|i| link_id(&world, joint_handles[i]));
        let finger_links = [
            link_id(&world, joint_handles[6]),
            link_id(&world, joint_handles[7]),
        ];
        // Couple the fingers 1:1 (uncoupled force-limited fingers grip off-centre).
        let (mb, _) = world
            .multibody_joints
            .get_mut(joint_handles[6])
            .expect("finger joint exists");
        mb.add_dof_coupling(MultibodyDofCoupling {
            link1: finger_links[0],
            dof1: 0,
            axis1: JointAxis::LinX as usize,
            link2: finger_links[1],
            dof2: 0,
            axis2: JointAxis::LinX as usize,
            coeff: 1.0,
            offset: 0.0,
        });
        let mut scene = Scene {
            world,
            arm_links,
            finger_links,
            root_joint: joint_handles[0],
            link_bodies,
            finger_bodies,
            pad_sensors,
            table,
            cube,
            stick,
            target,
            target_pos,
            reference: [0.0; 6],
        };
        scene.place_arm(&layout.q0);
        scene
    }

    /// Sets the arm to `q` with open fingers, at rest. Rapier only takes joint positions
    /// as displacements of an initialized multibody: one step with gravity off first.
    fn place_arm(&mut self, q: &[f64; 6]) {
        let gravity = self.world.gravity;
        self.world.gravity = Vector::ZERO;
        self.world.step();
        self.world.gravity = gravity;
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.root_joint)
            .expect("arm exists");
        let mut disp = vec![0.0f32; mb.ndofs()];
        for (i, &link) in self.arm_links.iter().enumerate() {
            let l = mb.link(link).expect("link");
            disp[l.assembly_id()] = q[i] as f32 - l.joint.coords()[3];
        }
        for &link in &self.finger_links {
            let l = mb.link(link).expect("link");
            disp[l.assembly_id()] = FINGER_OPEN - l.joint.coords()[0];
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&self.world.bodies, false);
        mb.update_rigid_bodies(&mut self.world.bodies, false);
        // Move the colliders with their bodies and refresh contacts and sensors, so the
        // first observation describes the placed arm.
        let w = &mut self.world;
        for (_, collider) in w.colliders.iter_mut() {
            if let (Some(body), Some(local)) = (collider.parent(), collider.position_wrt_parent()) {
                let pose = *w.bodies[body].position() * *local;
                collider.set_position(pose);
            }
        }
        self.world.detect_collisions(&(), &());
        self.reference = q.map(|x| x as f32);
        self.set_arm_motors(&[0.0; 6]);
    }

    /// Arm joint angles and velocities, and finger joint positions and velocities.
    pub fn joints(&self) -> ([f32; 6], [f32; 6], [f32; 2], [f32; 2]) {
        let (mb, _) = self
            .world
            .multibody_joints
            .get(self.root_joint)
            .expect("arm");
        let mut q = [0.0; 6];
        let mut qd = [0.0; 6];
        for (i, &link) in self.arm_links.iter().enumerate() {
            let l = mb.link(link).expect("link");
            q[i] = l.joint.coords()[3];
            qd[i] = mb.joint_velocity(l)[0];
        }
        let mut f = [0.0; 2];
        let mut fd = [0.0; 2];
        for (k, &link) in self.finger_links.iter().enumerate() {
            let l = mb.link(link).expect("link");
            f[k] = l.joint.coords()[0];
            fd[k] = mb.joint_velocity(l)[0];
        }
        (q, qd, f, fd)
    }

    /// Integrates the commanded joint velocities into the references and drives the motors.
    fn set_arm_motors(&mut self, velocity: &[f32; 6]) {
        let (q, _, _, _) = self.joints();
        let dt = self.world.integration_parameters.dt;
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.root_joint)
            .expect("arm");
        for (i, &link) in self.arm_links.iter().enumerate() {
            let mut r = (self.reference[i] + velocity[i] * dt)
                .clamp(q[i] - REFERENCE_BAND, q[i] + REFERENCE_BAND);
            if let Some(limit) = JOINTS[i].limit {
                r = r.clamp(-limit as f32, limit as f32);
            }
            self.reference[i] = r;
            let joint = &mut mb.link_mut(link).expect("link").joint.data;
            joint.set_motor(JointAxis::AngX, r, velocity[i], ARM_STIFFNESS, ARM_DAMPING);
        }
    }

    fn set_fingers(&mut self, close: bool) {
        let target = if close { FINGER_CLOSED } else { FINGER_OPEN };
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.root_joint)
            .expect("arm");
        for &link in &self.finger_links {
            let joint = &mut mb.link_mut(link).expect("link").joint.data;
            joint.set_motor(
                JointAxis::LinX,
                target,
                0.0,
                FINGER_STIFFNESS,
                FINGER_DAMPING,
            );
        }
    }

    /// Advances one control period: joint velocity commands (rad/s) and the gripper.
    pub fn advance(&mut self, velocity: &[f32; 6], close: bool, substeps: u32) {
        self.set_fingers(close);
        for _ in 0..substeps {
            self.set_arm_motors(velocity);
            self.world.step();
        }
    }

    fn touches(&self, sensor: ColliderHandle, object: ColliderHandle) -> bool {
        self.world
            .narrow_phase
            .intersection_pair(sensor, object)
            .unwrap_or(false)
    }

    /// Whether each finger pad's touch sensor touches `object`.
    pub fn pad_contacts(&self, object: ColliderHandle) -> [bool; 2] {
        [
            self.touches(self.pad_sensors[0], object),
            self.touches(self.pad_sensors[1], object),
        ]
    }

    /// Whether a collider is in contact with the table.
    pub fn on_table(&self, object: ColliderHandle) -> bool {
        self.world
            .narrow_phase
            .contact_pair(object, self.table)
            .is_some_and(|p| p.has_any_active_contact())
    }

    /// The facts that rewards, heuristics and terminations are computed from.
    pub fn facts(&self) -> Facts {
        let b = &self.world.bodies;
        let pads = [
            b[self.finger_bodies[0]].translation(),
            b[self.finger_bodies[1]].translation(),
        ];
        let flange = b[self.link_bodies[6]].rotation();
        let cube_contacts = self.pad_contacts(self.cube.1);
        let stick_contacts = self.stick.map(|s| self.pad_contacts(s.1));
        Facts {
            gripper: (pads[0] + pads[1]) * 0.5,
            pads,
            gripper_up: -(*flange * Vector::Z),
            cube: b[self.cube.0].translation(),
            stick: self.stick.map(|s| b[s.0].translation()),
            target: self.target_pos,
            cube_contacts,
            stick_contacts: stick_contacts.unwrap_or([false; 2]),
            cube_in_target: cube_touches_target(
                b[self.cube.0].translation(),
                b[self.cube.0].rotation().to_array(),
                self.target_pos,
            ),
            stick_on_table: self.stick.is_some_and(|s| self.on_table(s.1)),
        }
    }
}

/// The simulator facts of one instant that the task rules are defined on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Facts {
    /// O_g: the grasp centre, midway between the finger pads.
    pub gripper: Vector,
    /// O_f: the centre of each finger pad.
    pub pads: [Vector; 2],
    /// g_v: the unit vector opposite the gripper's approach axis; +z when pointing down.
    pub gripper_up: Vector,
    pub cube: Vector,
    pub stick: Option<Vector>,
    pub target: Vector,
    /// Touch sensor of each pad on the cube / on the stick.
    pub cube_contacts: [bool; 2],
    pub stick_contacts: [bool; 2],
    /// The target's detection sensor (a ball) touches the cube: computed from the poses
    /// after the step (rapier's sensor report is one substep behind), so that the state
    /// alone decides it (what hindsight relabelling needs).
    pub cube_in_target: bool,
    pub stick_on_table: bool,
}

impl Facts {
    fn object(&self, task: Ur3Task) -> (Vector, [bool; 2]) {
        match task {
            Ur3Task::PickAndDrag => (self.stick.unwrap_or(self.cube), self.stick_contacts),
            Ur3Task::PickAndLift => (self.cube, self.cube_contacts),
        }
    }
}

/// r_grasping(O): 1 when both pad sensors touch O (R: "grasping" = both pads in contact).
pub fn grasping(contacts: [bool; 2]) -> f32 {
    if contacts[0] && contacts[1] {
        1.0
    } else {
        0.0
    }
}

/// r_fingers(O) = -cos(psi), psi the angle between the vectors from O to the two pads.
pub fn fingers(object: Vector, pads: [Vector; 2]) -> f32 {
    let a = pads[0] - object;
    let b = pads[1] - object;
    let n = a.length() * b.length();
    if n < 1e-12 {
        return 0.0;
    }
    -(a.dot(b) / n).clamp(-1.0, 1.0)
}

/// f_gripper = cos(angle(g_v, z)).
pub fn gripper_alignment(up: Vector) -> f32 {
    up.normalize_or_zero().dot(Vector::Z)
}

/// The reward terms of `task` at step `t` (1-based, after the step), in the order of
/// [`LIFT_TERMS`] / [`DRAG_TERMS`].
pub fn reward_terms(task: Ur3Task, f: &Facts, t: u32) -> [f32; MAX_TERMS] {
    let (object, contacts) = f.object(task);
    let success = if f.cube_in_target {
        T_MAX - t as f32
    } else {
        0.0
    };
    let mut r = [0.0; MAX_TERMS];
    r[success_term(task)] = success;
    r[term::REACHING] = -f.gripper.distance(object);
    r[term::FINGERS] = fingers(object, f.pads);
    r[term::GRASPING] = grasping(contacts);
    match task {
        Ur3Task::PickAndDrag => {
            r[term::DRAG_MOVING_STICK_CUBE] = -object.distance(f.cube);
            r[term::DRAG_MOVING_CUBE_TARGET] = -f.cube.distance(f.target);
        }
        Ur3Task::PickAndLift => {
            r[term::LIFT_MOVING] = -f.cube.distance(f.target);
        }
    }
    r
}

/// Where `task`'s r_success is among its terms.
pub fn success_term(task: Ur3Task) -> usize {
    match task {
        Ur3Task::PickAndDrag => term::DRAG_SUCCESS,
        Ur3Task::PickAndLift => term::LIFT_SUCCESS,
    }
}

/// Where `task`'s r_moving to the target is among its terms.
fn moving_to_target_term(task: Ur3Task) -> usize {
    match task {
        Ur3Task::PickAndDrag => term::DRAG_MOVING_CUBE_TARGET,
        Ur3Task::PickAndLift => term::LIFT_MOVING,
    }
}

/// The reward of a step: the sum of `task`'s terms with r_success times
/// `env.success_scale`, plus `env.reward_offset`, less `env.failure_penalty` if a failure
/// ends the episode there (the terms themselves stay the paper's).
pub fn step_reward(
    task: Ur3Task,
    terms: &[f32; MAX_TERMS],
    outcome: Outcome,
    cfg: &EnvConfig,
) -> f32 {
    let penalty = match outcome {
        Outcome::Failure(_) => cfg.failure_penalty,
        _ => 0.0,
    };
    let extra_success = (cfg.success_scale - 1.0) * terms[success_term(task)];
    terms.iter().sum::<f32>() + extra_success + cfg.reward_offset - penalty
}

/// Whether the target sensor (a ball of [`TARGET_RADIUS`] at `target`) touches the cube
/// at `cube` with orientation `quat` (x, y, z, w): the ball-box intersection rapier's
/// sensor reports.
pub fn cube_touches_target(cube: Vector, quat: [f32; 4], target: Vector) -> bool {
    let r = Rotation::from_xyzw(quat[0], quat[1], quat[2], quat[3]).normalize();
    let local = r.inverse() * (target - cube);
    let half = Vector::splat(CUBE_SIZE / 2.0);
    local.distance(local.clamp(-half, half)) <= TARGET_RADIUS
}

/// Hindsight relabelling (HER): transition `t` of `task` as if the target had been at
/// `goal` all along: the target in s and s', the heuristics that use it, the moving and
/// success terms, the reward and the end flags, as the env computes them (the offset and
/// any failure penalty are kept from `t`; a failure stays terminal).
pub fn relabel(task: Ur3Task, cfg: &EnvConfig, t: &Transition, goal: Vector) -> Transition {
    let mut r = *t;
    let at = state::target(task);
    let cube = |s: &[f32]| Vector::new(s[state::CUBE], s[state::CUBE + 1], s[state::CUBE + 2]);
    for s in [&mut r.state, &mut r.next_state] {
        s[at..at + 3].copy_from_slice(&goal.to_array());
    }
    let c2 = cube(&t.next_state);
    let q = &t.next_state[state::CUBE + 3..state::CUBE + 7];
    let success = cube_touches_target(c2, [q[0], q[1], q[2], q[3]], goal);
    let (moving, bonus) = (moving_to_target_term(task), success_term(task));
    r.terms[moving] = -c2.distance(goal);
    r.terms[bonus] = if success {
        T_MAX - (t.step + 1) as f32
    } else {
        0.0
    };
    r.reward = t.reward
        + (r.terms[moving] - t.terms[moving])
        + cfg.success_scale * (r.terms[bonus] - t.terms[bonus]);
    // Heuristics: the distances to the target (appendix D.3, E.3).
    let stick = |s: &[f32]| Vector::new(s[state::STICK], s[state::STICK + 1], s[state::STICK + 2]);
    for (z, s) in [(&mut r.z, &t.state), (&mut r.next_z, &t.next_state)] {
        match task {
            Ur3Task::PickAndDrag => {
                z[2] = cube(s).distance(goal);
                z[3] = stick(s).distance(goal);
            }
            Ur3Task::PickAndLift => z[1] = cube(s).distance(goal),
        }
    }
    let was_success = t.terms[bonus] > 0.0;
    r.terminal = success || (t.terminal && !was_success);
    r.truncated = t.truncated && !success;
    r.relabelled = true;
    r.last = false;
    r
}

/// The heuristic information z = f(s) of `task` (appendix D.3 and E.3).
pub fn heuristic(task: Ur3Task, f: &Facts) -> Vec<f32> {
    let (object, contacts) = f.object(task);
    match task {
        Ur3Task::PickAndDrag => vec![
            f.gripper.distance(object),
            object.distance(f.cube),
            f.cube.distance(f.target),
            object.distance(f.target),
            grasping(contacts),
            fingers(object, f.pads),
            gripper_alignment(f.gripper_up),
        ],
        Ur3Task::PickAndLift => vec![
            f.gripper.distance(f.cube),
            f.cube.distance(f.target),
            grasping(contacts),
            fingers(f.cube, f.pads),
            gripper_alignment(f.gripper_up),
        ],
    }
}

/// Episode bookkeeping that the failure rules need beyond one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct History {
    /// Where the cube started (for the pushing rule).
    pub cube_start: Vector,
    /// The stick has been held off the table (for the dropping rule).
    pub stick_lifted: bool,
}

impl History {
    /// Updates the history with the facts of a new instant.
    pub fn observe(&mut self, f: &Facts) {
        if grasping(f.stick_contacts) > 0.0 && !f.stick_on_table {
            self.stick_lifted = true;
        }
    }
}

/// The outcome after step `t` of `cfg.max_steps` (Pick-and-Lift's pushing rule only with
/// `cfg.push_terminates`).
pub fn outcome(task: Ur3Task, f: &Facts, h: &History, t: u32, cfg: &EnvConfig) -> Outcome {
    if f.cube_in_target {
        return Outcome::Success;
    }
    if f.cube.z < -FALL_DEPTH {
        return Outcome::Failure(Failure::CubeFell);
    }
    match task {
        Ur3Task::PickAndDrag => {
            let untouched = !f.stick_contacts[0] && !f.stick_contacts[1];
            if h.stick_lifted && untouched && f.stick_on_table {
                return Outcome::Failure(Failure::StickDropped);
            }
        }
        Ur3Task::PickAndLift => {
            let moved = (f.cube.truncate() - h.cube_start.truncate()).length();
            let untouched = !f.cube_contacts[0] && !f.cube_contacts[1];
            if cfg.push_terminates && moved > PUSH_LIMIT && untouched {
                return Outcome::Failure(Failure::CubePushed);
            }
        }
    }
    if t >= cfg.max_steps {
        Outcome::TimeOut
    } else {
        Outcome::Running
    }
}

/// Pick-and-Lift or Pick-and-Drag behind the [`Env`] trait.
pub struct Ur3Env {
    task: Ur3Task,
    spec: EnvSpec,
    cfg: EnvConfig,
    scene: Scene,
    history: History,
    t: u32,
    layout: Layout,
}

/// The sizes, action space and term names of `task` under `cfg`, without building its
/// physics.
pub fn spec(task: Ur3Task, cfg: &EnvConfig) -> EnvSpec {
    let (z_dim, term_names) = match task {
        Ur3Task::PickAndDrag => (7, DRAG_TERMS),
        Ur3Task::PickAndLift => (5, LIFT_TERMS),
    };
    EnvSpec {
        task: task.task(),
        state_dim: state::paper_dim(task) + cfg.time_feature as usize,
        z_dim,
        action_dim: match cfg.action_space {
            ActionSpace::JointVelocity => 7,
            ActionSpace::Cartesian => cartesian::ACTION_DIM,
        },
        term_names,
        max_steps: cfg.max_steps,
        timeout_terminal: cfg.time_feature,
    }
}

impl Ur3Env {
    pub fn new(task: Ur3Task, cfg: EnvConfig) -> Self {
        let spec = spec(task, &cfg);
        let layout = Layout::sample(task, &mut Rng::new(0));
        let scene = Scene::build(&cfg, &layout);
        Self {
            task,
            spec,
            cfg,
            scene,
            history: History::default(),
            t: 0,
            layout,
        }
    }

    /// Which of the two tasks this env is.
    pub fn task(&self) -> Ur3Task {
        self.task
    }

    /// The simulated scene (for rendering, the expert and tests).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The layout the current episode started from.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Starts an episode from an explicit layout (for tests and constructed cases).
    pub fn reset_to(&mut self, layout: Layout) -> Observation {
        self.scene = Scene::build(&self.cfg, &layout);
        self.layout = layout;
        self.t = 0;
        let f = self.scene.facts();
        self.history = History {
            cube_start: f.cube,
            stick_lifted: false,
        };
        self.observe(&f)
    }

    /// The state vector in the documented layout (see `environments.md`): robot 29, cube
    /// 13, [stick 13,] target 13. Quaternions are (x, y, z, w).
    pub fn observe(&self, f: &Facts) -> Observation {
        let s = &self.scene;
        let b = &s.world.bodies;
        let (q, qd, fq, fqd) = s.joints();
        let mut state = Vec::with_capacity(self.spec.state_dim);
        state.extend_from_slice(&q);
        state.extend_from_slice(&qd);
        let flange = &b[s.link_bodies[6]];
        let tcp = flange
            .position()
            .transform_point(Vector::new(0.0, 0.0, TCP_OFFSET as f32));
        state.extend_from_slice(&tcp.to_array());
        state.extend_from_slice(&flange.rotation().to_array());
        state.extend_from_slice(&flange.velocity_at_point(tcp).to_array());
        state.extend_from_slice(&flange.angvel().to_array());
        state.extend_from_slice(&fq);
        state.extend_from_slice(&fqd);
        let mut body = |h: RigidBodyHandle| {
            let rb = &b[h];
            state.extend_from_slice(&rb.translation().to_array());
            state.extend_from_slice(&rb.rotation().to_array());
            state.extend_from_slice(&rb.linvel().to_array());
            state.extend_from_slice(&rb.angvel().to_array());
        };
        body(s.cube.0);
        if let Some(stick) = s.stick {
            body(stick.0);
        }
        state.extend_from_slice(&s.target_pos.to_array());
        state.extend_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        state.extend_from_slice(&[0.0; 6]);
        if self.cfg.time_feature {
            let max = self.cfg.max_steps as f32;
            state.push((max - self.t as f32) / max);
        }
        debug_assert_eq!(state.len(), self.spec.state_dim);
        Observation {
            state,
            z: heuristic(self.task, f),
        }
    }
}

impl Env for Ur3Env {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Observation {
        let layout = Layout::sample(self.task, &mut Rng::new(seed));
        self.reset_to(layout)
    }

    fn step(&mut self, action: &[f32]) -> Step {
        let scale = self.cfg.action_scale;
        let (velocity, gripper) = match self.cfg.action_space {
            ActionSpace::JointVelocity => (
                std::array::from_fn(|i| {
                    action[i].clamp(-1.0, 1.0) * JOINTS[i].max_speed as f32 * scale
                }),
                action[6],
            ),
            ActionSpace::Cartesian => {
                let q = self.scene.joints().0.map(|x| x as f64);
                let dt = self.cfg.control_dt as f64;
                let v = cartesian::joint_velocities(self.task, &q, action, dt, scale as f64);
                (v, action[cartesian::ACTION_DIM - 1])
            }
        };
        self.scene
            .advance(&velocity, gripper > 0.0, self.cfg.substeps);
        self.t += 1;
        let f = self.scene.facts();
        self.history.observe(&f);
        let terms = reward_terms(self.task, &f, self.t);
        let outcome = outcome(self.task, &f, &self.history, self.t, &self.cfg);
        Step {
            obs: self.observe(&f),
            reward: step_reward(self.task, &terms, outcome, &self.cfg),
            terms,
            outcome,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constructed instant: gripper at (0.3, 0, 0.1) with pads 2.5 cm either side along
    /// y, the cube between them, target 10 cm above, stick 20 cm to the side.
    fn facts() -> Facts {
        let g = Vector::new(0.3, 0.0, 0.1);
        Facts {
            gripper: g,
            pads: [
                g + Vector::new(0.0, 0.025, 0.0),
                g - Vector::new(0.0, 0.025, 0.0),
            ],
            gripper_up: Vector::Z,
            cube: g,
            stick: Some(g + Vector::new(0.0, 0.2, 0.0)),
            target: g + Vector::new(0.0, 0.0, 0.1),
            cube_contacts: [true, true],
            stick_contacts: [false, false],
            cube_in_target: false,
            stick_on_table: true,
        }
    }

    #[test]
    fn term_indices_name_the_terms() {
        use term::*;
        for (names, at) in [
            (
                LIFT_TERMS,
                &[
                    ("reaching", REACHING),
                    ("fingers", FINGERS),
                    ("grasping", GRASPING),
                    ("moving", LIFT_MOVING),
                    ("success_bonus", LIFT_SUCCESS),
                ][..],
            ),
            (
                DRAG_TERMS,
                &[
                    ("reaching", REACHING),
                    ("fingers", FINGERS),
                    ("grasping", GRASPING),
                    ("moving_stick_cube", DRAG_MOVING_STICK_CUBE),
                    ("moving_cube_target", DRAG_MOVING_CUBE_TARGET),
                    ("success_bonus", DRAG_SUCCESS),
                ][..],
            ),
        ] {
            assert_eq!(names.len(), at.len());
            for (name, i) in at {
                assert_eq!(names[*i], *name);
            }
        }
    }

    #[test]
    fn lift_reward_terms() {
        let f = facts();
        let r = reward_terms(Ur3Task::PickAndLift, &f, 7);
        assert_eq!(r[0], 0.0, "reaching: gripper at the cube");
        assert!(
            (r[1] - 1.0).abs() < 1e-6,
            "fingers: cube centred between the pads"
        );
        assert_eq!(r[2], 1.0, "grasping: both pads touch");
        assert!(
            (r[3] + 0.1).abs() < 1e-6,
            "moving: cube 10 cm from the target"
        );
        assert_eq!(r[4], 0.0, "no success yet");
        let mut g = f;
        g.cube_contacts = [true, false];
        g.cube = f.gripper + Vector::new(0.1, 0.0, 0.0);
        g.cube_in_target = true;
        let r = reward_terms(Ur3Task::PickAndLift, &g, 7);
        assert!((r[0] + 0.1).abs() < 1e-6);
        assert_eq!(r[2], 0.0, "one pad is not a grasp");
        assert_eq!(r[4], T_MAX - 7.0, "success pays T_max - step");
        // Both pads on the same side of the object: psi = 0, r_fingers = -1.
        let pads = [Vector::new(1.0, 0.0, 0.0), Vector::new(2.0, 0.0, 0.0)];
        assert!((fingers(Vector::ZERO, pads) + 1.0).abs() < 1e-6);
        // At right angles: 0.
        let pads = [Vector::new(1.0, 0.0, 0.0), Vector::new(0.0, 1.0, 0.0)];
        assert!(fingers(Vector::ZERO, pads).abs() < 1e-6);
    }

    #[test]
    fn drag_reward_terms_use_the_stick() {
        let mut f = facts();
        f.stick_contacts = [true, true];
        let r = reward_terms(Ur3Task::PickAndDrag, &f, 3);
        assert!((r[0] + 0.2).abs() < 1e-6, "reaching the stick");
        assert!(
            (r[1] + 1.0).abs() < 1e-5,
            "pads both on one side of the stick"
        );
        assert_eq!(r[2], 1.0, "grasping the stick");
        assert!((r[3] + 0.2).abs() < 1e-6, "moving: stick to cube");
        assert!((r[4] + 0.1).abs() < 1e-6, "moving: cube to target");
        assert_eq!(r[5], 0.0);
        f.cube_in_target = true;
        assert_eq!(reward_terms(Ur3Task::PickAndDrag, &f, 3)[5], T_MAX - 3.0);
    }

    #[test]
    fn the_failure_penalty_comes_off_failure_steps_only() {
        let lift = Ur3Task::PickAndLift;
        let terms = [-0.5, 0.25, 1.0, -0.25, 0.0, 0.0];
        let pushed = Outcome::Failure(Failure::CubePushed);
        let paper = EnvConfig::default();
        assert_eq!(
            step_reward(lift, &terms, pushed, &paper),
            0.5,
            "the paper: no penalty"
        );
        let cfg = EnvConfig {
            failure_penalty: 40.0,
            ..paper.clone()
        };
        assert_eq!(step_reward(lift, &terms, pushed, &cfg), -39.5);
        for other in [Outcome::Running, Outcome::Success, Outcome::TimeOut] {
            assert_eq!(step_reward(lift, &terms, other, &cfg), 0.5, "{other:?}");
        }
        let offset = EnvConfig {
            reward_offset: -2.0,
            ..cfg
        };
        assert_eq!(step_reward(lift, &terms, Outcome::Running, &offset), -1.5);
        assert_eq!(
            step_reward(lift, &terms, pushed, &offset),
            -41.5,
            "offset and penalty"
        );
        // r_success scaled: Lift's fifth term, Drag's sixth.
        let scaled = EnvConfig {
            success_scale: 3.0,
            ..EnvConfig::default()
        };
        let won = [-0.5, 0.25, 1.0, -0.25, 10.0, 0.0];
        assert_eq!(step_reward(lift, &won, Outcome::Success, &scaled), 30.5);
        let drag_won = [-0.5, 0.25, 1.0, -0.25, -0.5, 10.0];
        assert_eq!(
            step_reward(Ur3Task::PickAndDrag, &drag_won, Outcome::Success, &scaled),
            30.0
        );
    }

    #[test]
    fn heuristics() {
        let f = facts();
        let z = heuristic(Ur3Task::PickAndLift, &f);
        assert_eq!(z.len(), 5);
        assert_eq!(z[0], 0.0);
        assert!((z[1] - 0.1).abs() < 1e-6);
        assert_eq!(z[2], 1.0);
        assert!((z[3] - 1.0).abs() < 1e-6);
        assert_eq!(z[4], 1.0, "pointing down");
        let z = heuristic(Ur3Task::PickAndDrag, &f);
        assert_eq!(z.len(), 7);
        let d = |a: f32, b: f32| assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        d(z[0], 0.2);
        d(z[1], 0.2);
        d(z[2], 0.1);
        d(z[3], (0.2f32 * 0.2 + 0.1 * 0.1).sqrt());
        assert_eq!(z[4], 0.0, "the stick is not grasped");
        assert!(
            gripper_alignment(Vector::X).abs() < 1e-6,
            "horizontal approach axis"
        );
        assert!(
            (gripper_alignment(-Vector::Z) + 1.0).abs() < 1e-6,
            "pointing up"
        );
    }

    #[test]
    fn terminations() {
        let h = History {
            cube_start: facts().cube,
            stick_lifted: false,
        };
        let paper = EnvConfig::default();
        let lift = |f: &Facts, h: &History, t| outcome(Ur3Task::PickAndLift, f, h, t, &paper);
        let mut f = facts();
        assert_eq!(lift(&f, &h, 5), Outcome::Running);
        assert_eq!(lift(&f, &h, 100), Outcome::TimeOut);
        assert!(Outcome::TimeOut.is_truncated() && !Outcome::TimeOut.is_terminal());
        f.cube_in_target = true;
        assert_eq!(
            lift(&f, &h, 100),
            Outcome::Success,
            "success wins over the time-out"
        );
        assert!(Outcome::Success.is_terminal());
        let mut f = facts();
        f.cube.z = -FALL_DEPTH - 0.01;
        assert_eq!(lift(&f, &h, 5), Outcome::Failure(Failure::CubeFell));
        // Displaced while held: fine; displaced while untouched: pushing.
        let mut f = facts();
        f.cube.x += PUSH_LIMIT + 0.01;
        assert_eq!(lift(&f, &h, 5), Outcome::Running);
        f.cube_contacts = [false, false];
        assert_eq!(lift(&f, &h, 5), Outcome::Failure(Failure::CubePushed));
        let no_push_rule = EnvConfig {
            push_terminates: false,
            ..EnvConfig::default()
        };
        assert_eq!(
            outcome(Ur3Task::PickAndLift, &f, &h, 5, &no_push_rule),
            Outcome::Running,
            "env.push_terminates = false"
        );
        f.cube.x = h.cube_start.x + PUSH_LIMIT - 0.005;
        assert_eq!(
            lift(&f, &h, 5),
            Outcome::Running,
            "small nudges are allowed"
        );
        // Pick-and-Drag: a stick on the table is only dropped after it was lifted.
        let drag = |f: &Facts, h: &History| outcome(Ur3Task::PickAndDrag, f, h, 5, &paper);
        let f = facts();
        assert_eq!(drag(&f, &h), Outcome::Running);
        let mut held = facts();
        held.stick_contacts = [true, true];
        held.stick_on_table = false;
        let mut h2 = h;
        h2.observe(&held);
        assert!(h2.stick_lifted);
        assert_eq!(drag(&f, &h2), Outcome::Failure(Failure::StickDropped));
        let mut f = facts();
        f.cube.x += 0.2;
        assert_eq!(
            drag(&f, &h),
            Outcome::Running,
            "pushing the cube is the Drag task"
        );
    }
}
