//! Helpers for the cross-process tests: find the workspace's release binaries and run them
//! under a watchdog, so that a hung process fails its test instead of the suite.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The directory holding the workspace's binaries (next to this test's own executable).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>
    exe.parent()
        .and_then(|deps| deps.parent())
        .expect("test runs from target/<profile>/deps")
        .to_path_buf()
}

/// A command for `program` whose SIGINT, SIGTERM and SIGHUP start at their defaults,
/// whatever this test inherited: a suite started from a background job (`cmd &` in a
/// script ignores SIGINT) tests the processes as a terminal starts them.
pub fn command(program: impl AsRef<std::ffi::OsStr>) -> Command {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(program);
    // SAFETY: signal(2) between fork and exec is async-signal-safe.
    unsafe {
        c.pre_exec(|| {
            for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
                libc::signal(signal, libc::SIG_DFL);
            }
            Ok(())
        });
    }
    c
}

/// A command for one of the workspace's binaries (`actor`, `replay`, `learner`, `lab`),
/// run from the workspace root.
pub fn bin(name: &str) -> Command {
    let path = bin_dir().join(name);
    assert!(
        path.exists(),
        "{} is missing: run the tests with `cargo test --release --workspace`",
        path.display()
    );
    let mut c = command(path);
    c.current_dir(workspace_root());
    c
}

/// A command for one of the project's scripts (`deploy/local.sh`), run from the
/// workspace root.
pub fn script(path: &str) -> Command {
    let root = workspace_root();
    let mut c = command(root.join(path));
    c.current_dir(root);
    c
}

/// The workspace root (where configs/ lives).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// Asserts that each of `files` is byte for byte the same in directories `a` and `b`.
pub fn assert_same_files(a: &std::path::Path, b: &std::path::Path, files: &[&str], why: &str) {
    for f in files {
        let read = |d: &std::path::Path| {
            std::fs::read(d.join(f)).unwrap_or_else(|e| panic!("{}/{f}: {e}", d.display()))
        };
        assert!(read(a) == read(b), "{f} differs: {why}");
    }
}

/// Copies directory `from` into `to` (created), recursively.
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// Runs `cmd` to completion, killing it after `timeout`; panics on a time-out.
pub fn run(mut cmd: Command, timeout: Duration) -> Output {
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    wait_with_watchdog(cmd.spawn().expect("spawn"), timeout)
}

/// Waits for `child` and collects its output, killing it after `timeout`; panics on a
/// time-out.
pub fn wait_with_watchdog(mut child: std::process::Child, timeout: Duration) -> Output {
    let start = Instant::now();
    loop {
        match child.try_wait().expect("wait") {
            Some(_) => return child.wait_with_output().expect("output"),
            None if start.elapsed() > timeout => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("process {} did not finish within {timeout:?}", child.id());
            }
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// The last lines of every process log of the run in `run_dir`, for failure messages.
pub fn run_logs(run_dir: &std::path::Path) -> String {
    let mut s = String::new();
    let Ok(dir) = std::fs::read_dir(run_dir.join("logs")) else {
        return format!("(no logs in {})", run_dir.display());
    };
    for f in dir.flatten() {
        let text = std::fs::read_to_string(f.path()).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(15)..].join("\n");
        s += &format!("--- {}\n{tail}\n", f.path().display());
    }
    s
}

/// A JSON array of counts (e.g. a counter per actor) as numbers.
pub fn u64s(v: &serde_json::Value) -> Vec<u64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_u64().unwrap_or_else(|| panic!("not a count: {x}")))
        .collect()
}

/// The values of the column `name` of a run's CSV file (`episodes.csv`, ...), row by row.
pub fn csv_column(path: &std::path::Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    let column = header
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("{}: no column {name} in {header}", path.display()));
    lines
        .map(|l| l.split(',').nth(column).unwrap_or_default().to_string())
        .collect()
}

/// stdout and stderr as text.
pub fn texts(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A distributed run started as the launcher does: replay, learner and N actors, each a
/// real process, with its own iceoryx2 root and shared-memory prefix so that parallel
/// tests never meet. Dropping it kills whatever still runs.
pub struct Cluster {
    pub run_dir: PathBuf,
    pub runs_dir: PathBuf,
    pub shm_prefix: String,
    pub iox_root: PathBuf,
    children: Vec<(String, std::process::Child)>,
}

/// A fresh, unique name for a test's run.
pub fn unique(tag: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{tag}{}x{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

impl Cluster {
    /// The config flags every process of this cluster gets, after the caller's `sets`.
    pub fn flags(&self, config: &str, sets: &[String]) -> Vec<String> {
        let mut v = vec!["--config".to_string(), config.to_string()];
        for s in sets {
            v.push("--set".into());
            v.push(s.clone());
        }
        v
    }

    /// Starts replay, learner and `actors` actors of `config` with `sets`; `replay_args`
    /// go to the replay process (e.g. `--slow-us`).
    pub fn start(
        tag: &str,
        config: &str,
        sets: &[&str],
        actors: u32,
        replay_args: &[&str],
    ) -> Cluster {
        Self::new(tag, config, sets, Some(actors), replay_args)
    }

    /// A cluster in an iceoryx2 domain of its own; `actors` None: replay alone.
    fn new(
        tag: &str,
        config: &str,
        sets: &[&str],
        actors: Option<u32>,
        replay_args: &[&str],
    ) -> Cluster {
        let id = unique(tag);
        let base = std::env::temp_dir().join(format!("cluster-{id}"));
        let iox_root = base.join("iox");
        std::fs::create_dir_all(&iox_root).unwrap();
        let shm_prefix = format!("ebt{id}_");
        let shipped =
            std::fs::read_to_string(workspace_root().join("configs/iceoryx2.toml")).unwrap();
        let cfg = shipped
            .replace("prefix = \"ebeac_\"", &format!("prefix = \"{shm_prefix}\""))
            .replace(
                "root-path = \"/tmp/iceoryx2/\"",
                &format!("root-path = \"{}/\"", iox_root.display()),
            );
        std::fs::write(base.join("iceoryx2.toml"), cfg).unwrap();
        Self::launch(
            &id,
            &base,
            (shm_prefix, iox_root),
            config,
            sets,
            actors,
            replay_args,
        )
    }

    /// Only the replay process of a run of `config` (no learner, no actors).
    pub fn replay_alone(tag: &str, config: &str, sets: &[&str]) -> Cluster {
        Self::new(tag, config, sets, None, &[])
    }

    /// Another run in the same iceoryx2 domain (config, prefix, root) as `self`.
    pub fn next_in_domain(&self, tag: &str, config: &str, sets: &[&str], actors: u32) -> Cluster {
        let id = unique(tag);
        let base = self.runs_dir.parent().expect("cluster base").to_path_buf();
        Self::launch(
            &id,
            &base,
            (self.shm_prefix.clone(), self.iox_root.clone()),
            config,
            sets,
            Some(actors),
            &[],
        )
    }

    /// Starts replay and, unless `actors` is None (replay alone, one actor in its
    /// config), the learner and the actors.
    fn launch(
        id: &str,
        base: &std::path::Path,
        (shm_prefix, iox_root): (String, PathBuf),
        config: &str,
        sets: &[&str],
        actors: Option<u32>,
        replay_args: &[&str],
    ) -> Cluster {
        let runs_dir = base.join("runs");
        let iox_cfg = base.join("iceoryx2.toml");
        let mut all: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        all.push(format!("runtime.run_id=\"{id}\""));
        all.push(format!("runtime.actors={}", actors.unwrap_or(1)));
        all.push(format!("train.runs_dir=\"{}\"", runs_dir.display()));
        all.push(format!("runtime.iceoryx2_config=\"{}\"", iox_cfg.display()));
        let run_dir = runs_dir.join(id);
        let logs = run_dir.join("logs");
        std::fs::create_dir_all(&logs).unwrap();
        let mut c = Cluster {
            run_dir,
            runs_dir,
            shm_prefix,
            iox_root,
            children: Vec::new(),
        };
        let flags = c.flags(config, &all);
        let spawn = |name: &str, bin_name: &str, args: Vec<String>| {
            let mut cmd = bin(bin_name);
            cmd.args(&args)
                .stdin(Stdio::null())
                .stdout(std::fs::File::create(logs.join(format!("{name}.out"))).unwrap())
                .stderr(std::fs::File::create(logs.join(format!("{name}.log"))).unwrap());
            (name.to_string(), cmd.spawn().expect("spawn"))
        };
        let mut replay = vec!["run".to_string()];
        replay.extend(flags.clone());
        replay.extend(replay_args.iter().map(|s| s.to_string()));
        c.children.push(spawn("replay", "replay", replay));
        let Some(actors) = actors else {
            return c;
        };
        let mut learner = vec!["run".to_string(), "--json".to_string()];
        learner.extend(flags.clone());
        c.children.push(spawn("learner", "learner", learner));
        for a in 0..actors {
            let mut args = vec!["run".to_string(), "--actor".to_string(), a.to_string()];
            args.extend(flags.clone());
            c.children.push(spawn(&format!("actor-{a}"), "actor", args));
        }
        c
    }

    /// The process `name` ("replay", "learner", "actor-0", ...) of this cluster.
    pub fn process(&mut self, name: &str) -> &mut std::process::Child {
        &mut self
            .children
            .iter_mut()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no process {name}"))
            .1
    }

    /// Kills every process with SIGKILL (no cleanup of their own) and reaps them.
    pub fn kill_hard(&mut self) {
        for (_, child) in self.children.iter_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
        self.children.clear();
    }

    /// Waits for every process (killing all after `timeout`); returns each exit code.
    pub fn wait(&mut self, timeout: Duration) -> Vec<(String, Option<i32>)> {
        let start = Instant::now();
        let mut codes = Vec::new();
        for (name, child) in self.children.iter_mut() {
            loop {
                if let Some(status) = child.try_wait().expect("wait") {
                    codes.push((name.clone(), status.code()));
                    break;
                }
                if start.elapsed() > timeout {
                    let _ = child.kill();
                    let _ = child.wait();
                    codes.push((name.clone(), None));
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        self.children.clear();
        codes
    }

    /// A process's final counters (`<run dir>/counters/<name>.json`).
    pub fn counters(&self, name: &str) -> serde_json::Value {
        let p = self.run_dir.join("counters").join(format!("{name}.json"));
        let text = std::fs::read_to_string(&p)
            .unwrap_or_else(|e| panic!("{}: {e}\n{}", p.display(), self.logs()));
        serde_json::from_str(&text).unwrap()
    }

    /// All processes' logs, for failure messages.
    pub fn logs(&self) -> String {
        run_logs(&self.run_dir)
    }

    /// Shared-memory files of this cluster's nodes and services still in /dev/shm (the one
    /// `*.global_mgmt` segment iceoryx2 keeps per config prefix is not per process).
    pub fn leftover_shm(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.flatten()
                    .map(|f| f.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&self.shm_prefix) && !n.ends_with(".global_mgmt"))
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for (_, child) in self.children.iter_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
        if let Ok(d) = std::fs::read_dir("/dev/shm") {
            for f in d.flatten() {
                if f.file_name()
                    .to_string_lossy()
                    .starts_with(&self.shm_prefix)
                {
                    let _ = std::fs::remove_file(f.path());
                }
            }
        }
    }
}
