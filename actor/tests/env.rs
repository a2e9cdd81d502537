//! The UR3 tasks under real rapier physics: state layout, determinism, reset ranges,
//! joint limits, gravity, the grasp and the scripted expert's success rates.

use actor::env::kinematics::{self as kin, JOINTS};
use actor::env::ur3::{ranges, state, Layout, Ur3Env, Ur3Task, CUBE_SIZE, STICK_HALF};
use actor::env::{Env, Outcome};
use actor::expert::{self, Expert};
use common::config::{ActionSpace, EnvConfig};
use common::Rng;

const TASKS: [Ur3Task; 2] = [Ur3Task::PickAndLift, Ur3Task::PickAndDrag];

fn env(task: Ur3Task) -> Ur3Env {
    Ur3Env::new(task, EnvConfig::default())
}

fn vec3(s: &[f32], at: usize) -> [f64; 3] {
    [s[at] as f64, s[at + 1] as f64, s[at + 2] as f64]
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|i| (a[i] - b[i]).abs() < tol)
}

#[test]
fn state_dimensions_and_layout() {
    for (task, dim, zdim) in [(Ur3Task::PickAndLift, 55, 5), (Ur3Task::PickAndDrag, 68, 7)] {
        let mut e = env(task);
        assert_eq!(
            (e.spec().state_dim, e.spec().z_dim, e.spec().action_dim),
            (dim, zdim, 7)
        );
        let obs = e.reset(11);
        let l = e.layout().clone();
        let s = &obs.state;
        assert_eq!((s.len(), obs.z.len()), (dim, zdim), "{task:?}");
        for i in 0..6 {
            assert!(
                (s[state::JOINT_POS + i] as f64 - l.q0[i]).abs() < 1e-5,
                "joint {i}"
            );
        }
        // The end-effector block is the grasp centre of the DH forward kinematics.
        let tcp = kin::tcp_pose(&l.q0).translation.vector;
        assert!(
            close(vec3(s, state::EE_POS), [tcp.x, tcp.y, tcp.z], 1e-4),
            "{task:?}"
        );
        for (i, f) in s[state::FINGER_POS..state::FINGER_POS + 2]
            .iter()
            .enumerate()
        {
            assert!(
                (f - actor::env::ur3::FINGER_OPEN).abs() < 1e-4,
                "finger {i} open"
            );
        }
        assert!(close(vec3(s, state::CUBE), l.cube, 1e-3));
        if let Some((stick, _)) = l.stick {
            assert!(close(vec3(s, state::STICK), stick, 1e-3));
        }
        let t = state::target(task);
        assert!(close(vec3(s, t), l.target, 1e-6));
        assert_eq!(
            &s[t + 3..t + 13],
            &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        );
        // Quaternions are unit; the initial state is at rest.
        let objects = if task == Ur3Task::PickAndDrag { 3 } else { 2 };
        for at in
            std::iter::once(state::EE_QUAT).chain((0..objects).map(|k| state::CUBE + 13 * k + 3))
        {
            let n: f32 = s[at..at + 4].iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-4, "quaternion at {at}");
        }
        assert!(s[state::JOINT_VEL..state::JOINT_VEL + 6]
            .iter()
            .all(|v| v.abs() < 1e-6));
    }
}

#[test]
fn same_seed_same_actions_bit_identical() {
    for task in TASKS {
        let (mut a, mut b) = (env(task), env(task));
        let mut rng = Rng::new(5);
        assert_eq!(a.reset(42), b.reset(42));
        for _ in 0..100 {
            let act: Vec<f32> = (0..7).map(|_| rng.range(-1.0, 1.0) as f32).collect();
            let (sa, sb) = (a.step(&act), b.step(&act));
            let bits = |s: &actor::env::Step| {
                s.obs
                    .state
                    .iter()
                    .chain(&s.obs.z)
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&sa), bits(&sb), "{task:?}");
            assert_eq!(sa.reward.to_bits(), sb.reward.to_bits());
            assert_eq!(sa.outcome, sb.outcome);
        }
        // A different seed is a different episode.
        assert_ne!(a.reset(42).state, b.reset(43).state);
    }
}

#[test]
fn resets_stay_in_the_documented_ranges() {
    let within = |x: f64, r: (f64, f64)| x >= r.0 - 1e-9 && x <= r.1 + 1e-9;
    let polar = |p: [f64; 3]| (p[0].hypot(p[1]), p[1].atan2(p[0]));
    let mut cube_r = (f64::MAX, f64::MIN);
    for seed in 0..300 {
        let l = Layout::sample(Ur3Task::PickAndLift, &mut Rng::new(seed));
        let (r, phi) = polar(l.cube);
        assert!(within(r, ranges::LIFT_CUBE_R) && within(phi, ranges::LIFT_CUBE_PHI));
        assert!(within(l.cube_yaw, ranges::CUBE_YAW));
        assert!(
            (l.cube[2] - CUBE_SIZE as f64 / 2.0).abs() < 1e-9,
            "on the table"
        );
        let (tr, tphi) = polar(l.target);
        assert!(within(tr, ranges::LIFT_TARGET_R) && within(tphi, ranges::LIFT_TARGET_PHI));
        assert!(within(l.target[2], ranges::LIFT_TARGET_Z));
        let sep = (l.target[0] - l.cube[0]).hypot(l.target[1] - l.cube[1]);
        assert!(sep >= ranges::LIFT_MIN_SEPARATION);
        for (q, h) in l.q0.iter().zip(kin::HOME) {
            assert!((q - h).abs() <= actor::env::ur3::HOME_NOISE);
        }
        cube_r = (cube_r.0.min(r), cube_r.1.max(r));

        let d = Layout::sample(Ur3Task::PickAndDrag, &mut Rng::new(seed));
        let (r, phi) = polar(d.cube);
        assert!(within(r, ranges::DRAG_CUBE_R) && within(phi, ranges::DRAG_CUBE_PHI));
        let (tr, tphi) = polar(d.target);
        assert!((tr - r).abs() < 1e-9, "target at the cube's radius");
        assert!(within((tphi - phi).abs(), ranges::DRAG_TARGET_DPHI));
        let (stick, yaw) = d.stick.expect("a stick");
        let (sr, sphi) = polar(stick);
        assert!(within(sr, ranges::DRAG_STICK_R));
        assert!(within((sphi - phi).abs(), ranges::DRAG_STICK_DPHI));
        assert!(within(yaw - sphi, ranges::DRAG_STICK_YAW));
        assert!(
            (tphi - phi).signum() != (sphi - phi).signum(),
            "the stick starts on the far side from the target"
        );
        assert!((stick[2] - STICK_HALF[2] as f64).abs() < 1e-9);
    }
    // The ranges are used, not just respected.
    assert!(cube_r.0 < 0.29 && cube_r.1 > 0.39, "{cube_r:?}");
}

#[test]
fn joint_speed_and_position_limits_hold() {
    let mut e = env(Ur3Task::PickAndLift);
    e.reset(3);
    // Full speed one way for 3 s (540 deg at 180 deg/s reaches no limit), then the
    // elbow alone against its +-180 deg limit.
    let mut peak = [0.0f32; 6];
    for t in 0..160 {
        let a = if t < 60 {
            [1.0, 0.0, 0.0, 1.0, 1.0, 1.0, -1.0]
        } else {
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]
        };
        let s = e.step(&a).obs.state;
        for i in 0..6 {
            let v = s[state::JOINT_VEL + i];
            peak[i] = peak[i].max(v.abs());
            assert!(
                v.abs() <= JOINTS[i].max_speed as f32 * 1.05,
                "joint {i} at {v} rad/s"
            );
            if let Some(limit) = JOINTS[i].limit {
                assert!(
                    s[state::JOINT_POS + i].abs() <= limit as f32 + 0.01,
                    "joint {i}"
                );
            }
        }
        if t == 159 {
            let elbow = s[state::JOINT_POS + 2];
            assert!(
                (elbow - std::f32::consts::PI).abs() < 0.02,
                "elbow held at its limit: {elbow}"
            );
        }
    }
    // The commanded speeds were actually reached.
    for i in [0, 3, 4, 5] {
        assert!(
            peak[i] > JOINTS[i].max_speed as f32 * 0.9,
            "joint {i} peaked at {}",
            peak[i]
        );
    }
}

#[test]
fn released_cube_falls_and_rests_on_the_table() {
    let mut e = env(Ur3Task::PickAndLift);
    let mut l = e.layout().clone();
    l.cube = [0.35, -0.25, 0.30];
    l.cube_yaw = 0.3;
    e.reset_to(l);
    let mut s = Vec::new();
    for _ in 0..40 {
        s = e.step(&[0.0; 7]).obs.state;
    }
    let z = s[state::CUBE + 2];
    assert!((z - CUBE_SIZE / 2.0).abs() < 2e-3, "cube centre at {z}");
    let speed: f32 = s[state::CUBE + 7..state::CUBE + 10]
        .iter()
        .map(|v| v * v)
        .sum::<f32>()
        .sqrt();
    assert!(speed < 1e-2, "at rest: {speed} m/s");
}

#[test]
fn a_grasp_holds_the_cube() {
    // At the default 4 substeps x 4 solver iterations and at the faster settings of
    // docs/measurements.md: 4 x 3 and 2 x 6 (largest axis 1.3, 2.3 and 2.5 mm in 2 s;
    // at 4 x 2 the cube slides 5 mm).
    for (substeps, solver_iterations) in [(4, 4), (4, 3), (2, 6)] {
        let cfg = EnvConfig {
            substeps,
            solver_iterations,
            ..EnvConfig::default()
        };
        grasp_holds(Ur3Env::new(Ur3Task::PickAndLift, cfg));
    }
}

/// The expert grasps and lifts; then it keeps the gripper still for 2 s.
fn grasp_holds(mut e: Ur3Env) {
    let mut l = Layout::sample(Ur3Task::PickAndLift, &mut Rng::new(8));
    l.target = [0.3, 0.3, 0.5]; // out of reach: the expert lifts and keeps carrying
    let mut obs = e.reset_to(l);
    let mut ex = Expert::new(Ur3Task::PickAndLift, ActionSpace::JointVelocity);
    let mut lifted_at = None;
    for t in 0..100 {
        let step = e.step(&ex.act(&obs));
        obs = step.obs;
        if lifted_at.is_none() && obs.state[state::CUBE + 2] > 0.08 {
            lifted_at = Some(t);
            break;
        }
    }
    assert!(lifted_at.is_some(), "the expert lifted the cube");
    let offset = |s: &[f32]| {
        let (c, g) = (vec3(s, state::CUBE), vec3(s, state::EE_POS));
        [c[0] - g[0], c[1] - g[1], c[2] - g[2]]
    };
    let before = offset(&obs.state);
    let hold = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    for _ in 0..40 {
        obs = e.step(&hold).obs;
        assert_eq!(obs.z[2], 1.0, "both pads keep touching the cube");
    }
    let after = offset(&obs.state);
    assert!(
        close(before, after, 3e-3),
        "the cube slipped: {before:?} -> {after:?}"
    );
    assert!(obs.state[state::CUBE + 2] > 0.07, "still up");
}

fn expert_rate(task: Ur3Task) -> (f64, expert::ExpertReport) {
    expert_rate_in(task, EnvConfig::default())
}

fn expert_rate_in(task: Ur3Task, cfg: EnvConfig) -> (f64, expert::ExpertReport) {
    let space = cfg.action_space;
    let mut e = Ur3Env::new(task, cfg);
    let report = expert::evaluate(&mut e, space, 1, 50);
    eprintln!("expert {}: {:?}", task.task().name(), report);
    (report.success_rate, report)
}

#[test]
fn expert_solves_pick_and_lift() {
    let (rate, r) = expert_rate(Ur3Task::PickAndLift);
    // Measured: 49 / 50 with the default config and master seed 1 (199 / 200 over 200).
    assert!(rate >= 0.9, "success rate {rate}: {r:?}");
    assert!(r.mean_terms["success_bonus"] > 0.0 && r.mean_terms["grasping"] > 0.0);
}

#[test]
fn expert_solves_pick_and_drag() {
    let (rate, r) = expert_rate(Ur3Task::PickAndDrag);
    // Measured: 50 / 50 with the default config and master seed 1 (200 / 200 over 200).
    assert!(rate >= 0.7, "success rate {rate}: {r:?}");
}

#[test]
fn episodes_end_by_the_rules() {
    // Doing nothing times out at 100 steps (a truncation, not terminal).
    let mut e = env(Ur3Task::PickAndLift);
    e.reset(2);
    let mut last = None;
    for t in 1..=100 {
        let s = e.step(&[0.0; 7]);
        assert_eq!(s.outcome.is_done(), t == 100, "step {t}");
        last = Some(s.outcome);
    }
    assert_eq!(last, Some(Outcome::TimeOut));
    // Sweeping the base round with the gripper low knocks the cube: pushing, terminal.
    let mut e = env(Ur3Task::PickAndLift);
    let mut l = e.layout().clone();
    // The cube where a finger (not a pad) will hit it when the base turns.
    let tcp = kin::tcp_pose(&l.q0).translation.vector;
    l.cube = [tcp.x + 0.053, tcp.y + 0.08, 0.025];
    l.cube_yaw = 0.0;
    let mut obs = e.reset_to(l);
    let mut ended = None;
    for _ in 0..100 {
        // Lower the gripper over the cube's radius, then turn the base towards it.
        let tcp = vec3(&obs.state, state::EE_POS);
        let down = if tcp[2] > 0.03 { 1.0 } else { 0.0 };
        let q = std::array::from_fn(|i| obs.state[i] as f64);
        let twist = nalgebra::Vector6::new(0.0, 0.0, -0.3 * down, 0.0, 0.0, 0.0);
        let mut dq = kin::dls_velocities(&q, &twist, 0.03);
        if down == 0.0 {
            dq[0] = 0.6;
        }
        let a: Vec<f32> = (0..6)
            .map(|i| (dq[i] / JOINTS[i].max_speed) as f32)
            .chain([-1.0])
            .collect();
        let s = e.step(&a);
        obs = s.obs;
        if s.outcome.is_done() {
            ended = Some(s.outcome);
            break;
        }
    }
    assert_eq!(
        ended,
        Some(Outcome::Failure(actor::env::Failure::CubePushed)),
        "pushing the cube ends the episode"
    );
}

fn cartesian() -> EnvConfig {
    EnvConfig {
        action_space: ActionSpace::Cartesian,
        ..EnvConfig::default()
    }
}

#[test]
fn expert_solves_both_tasks_with_cartesian_actions() {
    for (task, min) in [(Ur3Task::PickAndLift, 0.9), (Ur3Task::PickAndDrag, 0.7)] {
        let (rate, r) = expert_rate_in(task, cartesian());
        assert!(rate >= min, "{task:?} success rate {rate}: {r:?}");
    }
}

#[test]
fn cartesian_actions_move_the_grasp_centre_and_keep_it_down() {
    let mut e = Ur3Env::new(Ur3Task::PickAndLift, cartesian());
    assert_eq!(e.spec().action_dim, 5);
    let obs = e.reset(3);
    let start = vec3(&obs.state, state::EE_POS);
    let mut obs = obs;
    // +x at half speed for 10 steps (0.25 m/s * 0.5 s), then down into the floor.
    for _ in 0..10 {
        obs = e.step(&[0.5, 0.0, 0.0, 0.0, -1.0]).obs;
    }
    let moved = vec3(&obs.state, state::EE_POS);
    assert!(
        (moved[0] - start[0] - 0.125).abs() < 0.02 && (moved[1] - start[1]).abs() < 0.01,
        "{start:?} -> {moved:?}"
    );
    for _ in 0..40 {
        obs = e.step(&[0.0, 0.0, -1.0, 0.0, -1.0]).obs;
    }
    let low = actor::env::cartesian::workspace(Ur3Task::PickAndLift).0;
    let p = vec3(&obs.state, state::EE_POS);
    assert!(p[2] > low[2] - 0.005, "stopped at the floor: {p:?}");
    assert!(
        obs.z[4] > 0.99,
        "the gripper still points down: {}",
        obs.z[4]
    );
}

#[test]
fn the_time_feature_counts_down_and_ends_without_bootstrap() {
    let cfg = EnvConfig {
        time_feature: true,
        ..EnvConfig::default()
    };
    for task in TASKS {
        let mut e = Ur3Env::new(task, cfg.clone());
        let dim = state::paper_dim(task) + 1;
        assert_eq!(e.spec().state_dim, dim);
        assert!(e.spec().timeout_terminal);
        let obs = e.reset(4);
        assert_eq!(obs.state[dim - 1], 1.0);
        let s = e.step(&[0.0; 7]);
        assert!((s.obs.state[dim - 1] - 0.99).abs() < 1e-6);
    }
    assert!(
        !env(Ur3Task::PickAndLift).spec().timeout_terminal,
        "the paper bootstraps"
    );
}

#[test]
fn relabelling_with_the_true_target_changes_nothing_and_with_the_cube_succeeds() {
    use actor::acting::{run_episode, Agent};
    use actor::env::ur3::relabel;
    use common::transition::EpisodeId;
    for task in TASKS {
        let mut cfg = common::Config::default();
        cfg.run.task = task.task();
        cfg.env = EnvConfig {
            action_space: ActionSpace::Cartesian,
            time_feature: true,
            reward_offset: 2.5,
            success_scale: 5.0,
            ..EnvConfig::default()
        };
        let mut env = Ur3Env::new(task, cfg.env.clone());
        let spec = env.spec().clone();
        let mut expert = Agent::demonstrator(&cfg, &spec);
        let (mut steps, mut successes) = (0, 0);
        for e in 0..6u64 {
            let mut episode = Vec::new();
            let id = EpisodeId::default();
            run_episode(&mut env, &mut expert, 100 + e, 0.0, false, id, |t, _| {
                episode.push(*t)
            });
            let at = state::target(task);
            for t in &episode {
                let target =
                    rapier3d::prelude::Vector::new(t.state[at], t.state[at + 1], t.state[at + 2]);
                let mut same = relabel(task, &cfg.env, t, target);
                assert!(same.relabelled);
                same.relabelled = false;
                same.last = t.last;
                assert_eq!(&same, t, "{task:?} step {}", t.step);
                let c = &t.next_state[state::CUBE..];
                let cube = rapier3d::prelude::Vector::new(c[0], c[1], c[2]);
                let won = relabel(task, &cfg.env, t, cube);
                let bonus = won.terms[actor::env::ur3::success_term(task)];
                assert!(won.terminal && bonus == 100.0 - (t.step + 1) as f32);
                // The moving term becomes 0 and r_success is paid 5 times.
                let succ = actor::env::ur3::success_term(task);
                let moving = succ - 1;
                let want = t.reward - t.terms[moving] + 5.0 * (bonus - t.terms[succ]);
                assert!((won.reward - want).abs() < 1e-3, "{} vs {want}", won.reward);
                steps += 1;
            }
            successes += episode
                .last()
                .is_some_and(|t| t.terminal && t.reward > 50.0) as u32;
        }
        assert!(
            steps > 100 && successes >= 5,
            "{task:?}: {steps} steps, {successes} successes"
        );
    }
}
