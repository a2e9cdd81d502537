//! What a launch shows while it runs: a live progress bar on a terminal (from the run's
//! progress.json), the followed process's log on stdout otherwise (the learner's, or the
//! bridge's on an actors' host), from where this launch's part of it begins.

use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// The thread showing a launch's progress.
pub struct Follower {
    done: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

impl Follower {
    /// A progress bar of the run in `run_dir` while process `pid` lives if stderr is a
    /// terminal and `bar` is wanted; else `log` from byte `from` on, copied to stdout.
    pub fn start(run_dir: &Path, log: &Path, from: u64, bar: bool, pid: Option<u32>) -> Self {
        use std::io::IsTerminal;
        let done = Arc::new(AtomicBool::new(false));
        let flag = done.clone();
        let (run_dir, log) = (run_dir.to_path_buf(), log.to_path_buf());
        let thread = match pid {
            Some(pid) if bar && std::io::stderr().is_terminal() => {
                std::thread::spawn(move || show_bar(&run_dir, pid, &flag))
            }
            _ => std::thread::spawn(move || copy_log(&log, from, &flag)),
        };
        Self { done, thread }
    }

    /// `log` from its start, copied to stdout as it grows.
    pub fn log(log: &Path) -> Self {
        Self::start(log, log, 0, false, None)
    }

    /// Shows what is left and stops.
    pub fn finish(self) {
        self.done.store(true, Ordering::Relaxed);
        let _ = self.thread.join();
    }
}

/// The progress bar, once the learner has written the run's config.
fn show_bar(run_dir: &Path, pid: u32, done: &AtomicBool) {
    let alive = || Path::new(&format!("/proc/{pid}")).exists();
    while !run_dir.join("config.toml").is_file() {
        if done.load(Ordering::Relaxed) || !alive() {
            return;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    if let Err(e) = crate::progress::watch(run_dir, Some(pid)) {
        let _ = writeln!(std::io::stderr(), "progress: {e:#}");
    }
}

/// Copies `log` from byte `from` to stdout as it grows, until `done` (then what is left).
fn copy_log(log: &PathBuf, from: u64, done: &AtomicBool) {
    let mut at = from;
    let mut buf = Vec::new();
    loop {
        let last = done.load(Ordering::Relaxed);
        if let Ok(mut f) = std::fs::File::open(log) {
            buf.clear();
            if f.seek(std::io::SeekFrom::Start(at)).is_ok() && f.read_to_end(&mut buf).is_ok() {
                at += buf.len() as u64;
                // A stdout gone away (`| tee` stopped by Ctrl-C) loses the copy, nothing else.
                let mut out = std::io::stdout().lock();
                let _ = out.write_all(&buf).and_then(|()| out.flush());
            }
        }
        if last {
            return;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}
