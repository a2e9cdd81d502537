//! The binaries as a user runs them: JSON reports, and bad input answered with exit code
//! 2 and a message naming the file, the key and what was expected.

use std::time::Duration;
use tests::{bin, run, texts};

const LIMIT: Duration = Duration::from_secs(120);

fn json(stdout: &str) -> serde_json::Value {
    serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"))
}

#[test]
fn expert_prints_one_json_report() {
    let mut c = bin("actor");
    c.args([
        "expert",
        "--task",
        "pick-and-lift",
        "--episodes",
        "3",
        "--json",
    ]);
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let v = json(&stdout);
    for key in ["success_rate", "mean_return", "mean_length"] {
        assert!(v[key].is_number(), "{key} in {v}");
    }
    for term in ["reaching", "fingers", "grasping", "moving", "success_bonus"] {
        assert!(v["mean_terms"][term].is_number(), "term {term} in {v}");
    }
    assert!(v["success_rate"].as_f64().unwrap() > 0.0);
}

#[test]
fn bench_env_prints_steps_per_second() {
    for task in ["pick-and-lift", "pick-and-drag", "pendulum"] {
        let mut c = bin("actor");
        c.args(["bench-env", "--task", task, "--steps", "300", "--json"]);
        let out = run(c, LIMIT);
        let (stdout, stderr) = texts(&out);
        assert!(out.status.success(), "{stderr}");
        let v = json(&stdout);
        assert!(v["steps_per_s"].as_f64().unwrap() > 0.0, "{v}");
        assert!(v["substeps"].as_u64().unwrap() >= 1 && v["sim_time_per_step"].is_number());
    }
}

#[test]
fn render_writes_pngs() {
    let dir = std::env::temp_dir().join(format!("render-test-{}", std::process::id()));
    let mut c = bin("actor");
    c.args([
        "render",
        "--task",
        "pick-and-drag",
        "--every",
        "20",
        "--out",
    ])
    .arg(&dir);
    let out = run(c, LIMIT);
    assert!(out.status.success(), "{}", texts(&out).1);
    for name in ["pick-and-drag-state.png", "pick-and-drag-episode.png"] {
        let bytes = std::fs::read(dir.join(name)).expect(name);
        assert_eq!(&bytes[1..4], b"PNG", "{name} is a PNG");
        assert!(bytes.len() > 5_000, "{name} has content");
    }
    let gif = std::fs::read(dir.join("pick-and-drag-episode.gif")).expect("the GIF");
    assert_eq!(&gif[..6], b"GIF89a");
    assert!(gif.len() > 20_000, "an animation of the episode");
    std::fs::remove_dir_all(&dir).ok();
    // An --out that cannot be made is bad input (exit 2), for render and sweep alike.
    let mut c = bin("actor");
    c.args([
        "render",
        "--task",
        "pick-and-lift",
        "--out",
        "/proc/no-such/x",
    ]);
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("--out"), "{}", texts(&out).1);
    let mut c = bin("lab");
    c.args([
        "sweep",
        "--config",
        "configs/pendulum/sac.toml",
        "--seeds",
        "1",
    ])
    .args(["--out", "/proc/no-such/x"])
    .current_dir(tests::workspace_root());
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert!(texts(&out).1.contains("--out"), "{}", texts(&out).1);
}

/// Runs `actor expert` with `args`, expects exit code 2 and every `needle` in stderr.
fn rejected(args: &[&str], needles: &[&str]) {
    let mut c = bin("actor");
    c.args(["expert", "--episodes", "1"]).args(args);
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "args {args:?}: {stderr}");
    assert!(stdout.is_empty(), "nothing ran: {stdout}");
    for n in needles {
        assert!(stderr.contains(n), "{n:?} missing from: {stderr}");
    }
}

#[test]
fn bad_input_exits_2_with_file_key_and_expectation() {
    let dir = std::env::temp_dir().join(format!("bad-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let unknown = write("unknown.toml", "[env]\nsubstep = 8\n");
    rejected(&["--config", &unknown], &[&unknown, "substep", "substeps"]);
    let wrong = write("wrong.toml", "[env]\nmax_steps = \"long\"\n");
    rejected(&["--config", &wrong], &[&wrong, "env.max_steps", "u32"]);
    let range = write("range.toml", "[env]\nsolver_iterations = 0\n");
    rejected(
        &["--config", &range],
        &[&range, "env.solver_iterations", "1..=100"],
    );
    let broken = write("broken.toml", "[env\n");
    rejected(&["--config", &broken], &[&broken, "TOML"]);
    rejected(
        &["--config", "/no/such/file.toml"],
        &["/no/such/file.toml", "cannot read"],
    );
    let mut c = bin("actor");
    c.args(["expert", "--config", "/no/such/file.toml"]);
    let stderr = texts(&run(c, LIMIT)).1;
    assert_eq!(
        stderr.matches("No such file").count(),
        1,
        "said once: {stderr}"
    );
    rejected(
        &["--set", "env.control_dt=-1"],
        &["env.control_dt", "positive"],
    );
    rejected(&["--set", "nonsense"], &["KEY=VALUE"]);
    rejected(&["--task", "pendulum"], &["run.task", "pick-and-lift"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn shipped_configs_load() {
    // Every config below configs/ (the paper's, the learnable profile's, Pendulum's).
    fn check(dir: &std::path::Path, n: &mut u32) {
        for f in std::fs::read_dir(dir).unwrap() {
            let f = f.unwrap().path();
            if f.is_dir() {
                check(&f, n);
            } else if f.extension().is_some_and(|e| e == "toml")
                && !f
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("iceoryx2"))
            {
                let mut c = bin("actor");
                c.args(["bench-env", "--steps", "1", "--json", "--config"])
                    .arg(&f);
                let out = run(c, LIMIT);
                assert!(out.status.success(), "{}: {}", f.display(), texts(&out).1);
                *n += 1;
            }
        }
    }
    let mut n = 0;
    check(&tests::workspace_root().join("configs"), &mut n);
    assert!(n >= 36, "found {n} configs");
}

#[test]
fn learner_runs_on_the_bootstrapped_libtorch() {
    let mut c = bin("learner");
    c.args(["info", "--json"]);
    // Plain environment: the rpath must find libtorch without LD_LIBRARY_PATH.
    c.env_remove("LD_LIBRARY_PATH");
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    let v = json(&stdout);
    assert!(v["matmul_error"].as_f64().unwrap() < 1e-4, "{v}");
}

#[test]
fn the_launcher_refuses_bad_input_before_starting_anything() {
    let root = tests::workspace_root();
    // A run directory with a config but no checkpoint yet.
    let unfinished = std::env::temp_dir().join(format!("unfinished-{}", std::process::id()));
    std::fs::create_dir_all(&unfinished).unwrap();
    std::fs::copy(
        root.join("configs/pendulum/sac.toml"),
        unfinished.join("config.toml"),
    )
    .unwrap();
    let unfinished = unfinished.to_str().unwrap();
    // A run id whose directory exists: a new launch must not touch it.
    let existing = tests::unique("existing");
    let existing_dir = root.join("runs").join(&existing);
    std::fs::create_dir_all(existing_dir.join("counters")).unwrap();
    std::fs::copy(
        root.join("configs/pendulum/sac.toml"),
        existing_dir.join("config.toml"),
    )
    .unwrap();
    std::fs::write(
        existing_dir.join("counters/actor-0.json"),
        "{\"episodes\":7}",
    )
    .unwrap();
    // A run id whose directory holds someone's files but no config: not reused either.
    let foreign = tests::unique("foreign");
    let foreign_dir = root.join("runs").join(&foreign);
    std::fs::create_dir_all(&foreign_dir).unwrap();
    std::fs::write(foreign_dir.join("episodes.csv"), "p\n").unwrap();
    // An empty config file is not "the defaults".
    let empty = std::env::temp_dir().join(format!("empty-{}.toml", std::process::id()));
    std::fs::write(&empty, "").unwrap();
    let empty = empty.to_str().unwrap();
    for (args, needle) in [
        (vec!["1", "--run-id", foreign.as_str()], "not a run's"),
        (vec!["1", "--config", empty], "empty"),
        (
            vec![
                "1",
                "--set",
                "runtime.iceoryx2_config=\"/no/such/iceoryx2.toml\"",
            ],
            "runtime.iceoryx2_config",
        ),
        (vec!["1", "--run-id", "-x"], "runtime.run_id"),
        (vec!["0"], "runtime.actors"),
        (vec!["1", "--set", "ebe.epsilon=2"], "ebe.epsilon"),
        (vec!["1", "--bogus"], "--bogus"),
        (vec!["1", "--run-id", ".."], "runtime.run_id"),
        (vec!["1", "--run-id", "a/b"], "runtime.run_id"),
        (vec!["1", "--config"], "'--config <FILE>'"),
        (vec!["1", "--set"], "'--set <KEY=VALUE>'"),
        (
            vec!["1", "--run-id", existing.as_str()],
            "a run with this id exists",
        ),
        (vec!["--resume", "/no/such/run"], "config.toml"),
        (
            vec!["--resume", unfinished, "--config", "x.toml"],
            "--resume",
        ),
        (vec!["--resume", unfinished], "checkpoints/latest"),
        (vec!["0", "--resume", unfinished], "runtime.actors"),
    ] {
        let mut c = tests::script("deploy/local.sh");
        c.args(&args);
        let out = run(c, LIMIT);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(
            !stderr.contains("started") && !stderr.contains("resumed"),
            "{args:?}: nothing started: {stderr}"
        );
    }
    assert!(
        !std::path::Path::new(unfinished).join("logs").exists(),
        "nothing written"
    );
    assert_eq!(
        std::fs::read_to_string(existing_dir.join("counters/actor-0.json")).unwrap(),
        "{\"episodes\":7}",
        "the existing run is untouched"
    );
    assert!(!existing_dir.join("logs").exists());
    // train-local refuses the foreign directory too, and leaves its file as it was.
    let mut c = bin("learner");
    c.args([
        "train-local",
        "--config",
        "configs/pendulum/sac.toml",
        "--run-id",
    ])
    .arg(&foreign)
    .current_dir(&root);
    let out = run(c, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", texts(&out).1);
    assert_eq!(
        std::fs::read_to_string(foreign_dir.join("episodes.csv")).unwrap(),
        "p\n"
    );
    assert_eq!(
        std::fs::read_dir(&foreign_dir).unwrap().count(),
        1,
        "nothing added"
    );
    std::fs::remove_dir_all(&foreign_dir).ok();
    std::fs::remove_file(empty).ok();
    std::fs::remove_dir_all(&existing_dir).ok();
    std::fs::remove_dir_all(unfinished).ok();
}

#[test]
fn the_benchmark_and_claims_scripts_refuse_bad_flags_before_setting_up() {
    for (line, needle) in [
        ("bench-update.sh --steps", "--steps needs a number"),
        ("bench-update.sh --repeat 0", "--repeat: expected"),
        ("bench-mkl-vendor.sh --steps x", "--steps: expected"),
        ("bench-mkl-vendor.sh --bogus", "unknown argument --bogus"),
        ("claims.sh --jobs", "--jobs needs a number"),
        ("claims.sh --variant x", "--variant: expected"),
        ("claims.sh --mkl-dispatch y", "--mkl-dispatch: expected"),
        ("exploration.sh --regime nope", "--regime: expected"),
        ("exploration.sh --jobs 0", "--jobs: expected"),
        ("exploration.sh --seeds 4", "unknown argument --seeds"),
    ] {
        let mut words = line.split(' ');
        let mut c = tests::script(&format!("deploy/{}", words.next().unwrap()));
        c.args(words);
        let out = run(c, LIMIT);
        let (_, stderr) = texts(&out);
        assert_eq!(out.status.code(), Some(2), "{line}: {stderr}");
        assert!(stderr.contains(needle), "{line}: {stderr}");
        assert!(
            !stderr.contains("[bootstrap]"),
            "{line}: set-up not started: {stderr}"
        );
    }
}

#[test]
fn the_claim_statistics_count_a_seed_that_never_gets_there_as_never() {
    let root = tests::workspace_root();
    let dir = std::env::temp_dir().join(format!("claim-statistics-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("runs.csv");
    let header = std::fs::read_to_string(root.join("docs/results/claims/runs.csv")).unwrap();
    let mut text = header.lines().next().unwrap().to_string() + "\n";
    let names: Vec<String> = text.trim().split(',').map(String::from).collect();
    let column = |name: &str| names.iter().position(|n| n == name).unwrap();
    for (method, seed, steps) in [
        ("sac", 1, "300000"),
        ("sac", 2, "200000"),
        ("sac", 3, ""),
        ("sac_z", 1, "250000"),
        ("sac_z", 2, ""),
        ("sac_z", 3, ""),
    ] {
        // variant, config, method, task, seed, then the figures.
        let mut row = vec!["0.5".to_string(); names.len()];
        row[..5].clone_from_slice(&[
            "levers".into(),
            format!("pick-and-lift-{method}"),
            method.into(),
            "pick-and-lift".into(),
            seed.to_string(),
        ]);
        row[column("steps_to_half_success")] = steps.into();
        row[column("steps_to_range2")] = String::new();
        row[column("steps_to_range3")] = String::new();
        text += &(row.join(",") + "\n");
    }
    std::fs::write(&csv, text).unwrap();
    let script = root.join("docs/results/claims/claim_statistics.py");
    let mut c = std::process::Command::new("python3");
    c.arg(&script).arg("levers").arg(&csv);
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stderr}");
    for line in [
        "| SAC | 0.50 +- 0.00 (0.50, 0.50, 0.50) | 250k +- 50k, 2 of 3 (300k, 200k, never) |",
        "- SAC+z against SAC, to eval success >= 0.5: sooner on 1, later on 1, neither gets there on 1 of 3 seeds",
        "Not all in: DIAYN+z, DIAYN, EBE-AC(0.1), EBE-AC(0.2)+DIAYN (fewer than 3",
    ] {
        assert!(stdout.contains(line), "{line} in:\n{stdout}");
    }
    let mut c = std::process::Command::new("python3");
    c.arg(&script).arg("both").arg(&csv);
    let out = run(c, LIMIT);
    let (stdout, stderr) = texts(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("expected levers or without-levers, got both"),
        "{stderr}"
    );
    assert!(stdout.is_empty(), "nothing written: {stdout}");
    std::fs::remove_dir_all(&dir).ok();
}
