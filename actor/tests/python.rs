//! The Python environments (python/, built by deploy/python.sh) play the Rust env's
//! episodes bit for bit: the same seed and actions give the same states, rewards, terms
//! and outcomes, on both UR3 tasks in both action spaces and on Pendulum.

use actor::env::{self, Outcome};
use common::config::{Config, Task};
use common::Rng;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

/// The venv python of deploy/python.sh (`EBE_PYTHON` names another).
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("EBE_PYTHON") {
        return PathBuf::from(p);
    }
    let cache = std::env::var_os("EBE_CACHE").map_or_else(
        || PathBuf::from(std::env::var_os("HOME").expect("HOME")).join(".cache/ebe-ac"),
        PathBuf::from,
    );
    let p = cache.join("python/bin/python");
    assert!(
        p.exists(),
        "{} is missing: run deploy/python.sh first (deploy/test.sh does)",
        p.display()
    );
    p
}

/// The Python rollout of `request` (python/tests/test_envs.py --rollout).
fn python_rollout(request: &serde_json::Value) -> Vec<serde_json::Value> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../python/tests/test_envs.py");
    let mut child = Command::new(python())
        .arg(script)
        .arg("--rollout")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// f32 values read back from the JSON floats Python printed (exact for float32 values).
fn f32s(v: &serde_json::Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| (x.as_f64().unwrap() as f32).to_bits())
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_python_rollout_is_the_rust_envs_bit_for_bit() {
    let cases = [
        (Task::PickAndLift, "joint_velocity"),
        (Task::PickAndLift, "cartesian"),
        (Task::PickAndDrag, "joint_velocity"),
        (Task::PickAndDrag, "cartesian"),
        (Task::Pendulum, ""),
    ];
    for (task, space) in cases {
        let mut sets = vec![format!("run.task={:?}", task.name())];
        let mut kwargs = serde_json::Map::new();
        if !space.is_empty() {
            sets.push(format!("env.action_space={space:?}"));
            kwargs.insert("action_space".into(), space.into());
        }
        let cfg = Config::load(None, &sets).unwrap();
        let mut e = env::make(task, &cfg.env);
        let n = e.spec().action_dim;
        let mut rng = Rng::new(17);
        let actions: Vec<Vec<f32>> = (0..120)
            .map(|_| (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect())
            .collect();
        let seed = 41;
        let request = serde_json::json!({
            "task": task.name(), "env": kwargs, "seed": seed, "actions": actions,
        });
        let py = python_rollout(&request);
        let what = format!("{} {space}", task.name());
        let obs = e.reset(seed);
        assert_eq!(f32s(&py[0]["state"]), bits(&obs.state), "{what}: reset");
        let terms = e.spec().term_names.len();
        let mut steps = 0;
        for (t, a) in actions.iter().enumerate() {
            let s = e.step(a);
            let p = &py[t + 1];
            assert_eq!(
                f32s(&p["state"]),
                bits(&s.obs.state),
                "{what}: state at step {t}"
            );
            assert_eq!(
                (p["reward"].as_f64().unwrap() as f32).to_bits(),
                s.reward.to_bits(),
                "{what}: reward at step {t}"
            );
            assert_eq!(
                f32s(&p["terms"]),
                bits(&s.terms[..terms]),
                "{what}: terms at {t}"
            );
            assert_eq!(
                p["success"].as_bool(),
                Some(s.outcome == Outcome::Success),
                "{what}: {t}"
            );
            assert_eq!(
                p["time_out"].as_bool(),
                Some(s.outcome == Outcome::TimeOut),
                "{what}: {t}"
            );
            steps += 1;
            if s.outcome.is_done() {
                break;
            }
        }
        assert_eq!(py.len(), steps + 1, "{what}: the same episode length");
        assert!(steps >= 10, "{what}: a real episode ({steps} steps)");
    }
}
