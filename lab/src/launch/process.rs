//! A child process of a launch or a sweep: started from a sibling binary with its output
//! appended to log files, asked to stop with SIGTERM, and killed if it does not.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The path of binary `name` beside this one (`target/release/<name>`). A binary rebuilt
/// while this one runs leaves it unlinked (Linux then names it `... (deleted)`): the path
/// is the new one's.
pub fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("finding this binary's directory")?;
    let text = exe.to_string_lossy();
    let exe = text
        .strip_suffix(" (deleted)")
        .map_or(exe.clone(), PathBuf::from);
    Ok(exe.with_file_name(name))
}

/// How a process ended, as a shell reports it: its exit code, or 128 + the signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Exit(pub i32);

impl Exit {
    pub fn success(self) -> bool {
        self.0 == 0
    }

    /// The signal that killed it, if one did.
    pub fn signal(self) -> Option<i32> {
        (self.0 > 128).then_some(self.0 - 128)
    }

    fn of(status: std::process::ExitStatus) -> Self {
        use std::os::unix::process::ExitStatusExt;
        Self(
            status
                .code()
                .unwrap_or_else(|| 128 + status.signal().unwrap_or(0)),
        )
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.signal() {
            Some(s) => write!(f, "exit {}, signal {s}", self.0),
            None => write!(f, "exit {}", self.0),
        }
    }
}

/// A started child process.
pub struct Process {
    child: Child,
    pub started: Instant,
}

/// Opens `path` for appending (created if missing).
fn append(path: &Path) -> anyhow::Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))
}

impl Process {
    /// Starts `cmd` with no stdin, its stdout appended to `out` and its stderr to `err`
    /// (the same file for both is fine).
    pub fn start(mut cmd: Command, out: &Path, err: &Path) -> anyhow::Result<Self> {
        cmd.stdin(Stdio::null())
            .stdout(append(out)?)
            .stderr(append(err)?);
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {:?}", cmd.get_program()))?;
        Ok(Self {
            child,
            started: Instant::now(),
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends `signal` to it (ignored if it has ended and was not yet waited for).
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on the pid of a child this process started and has not reaped, so
        // the pid cannot belong to another process.
        unsafe { libc::kill(self.child.id() as i32, signal) };
    }

    /// Asks it to stop: SIGTERM (each process saves what it has and exits).
    pub fn ask_to_stop(&self) {
        self.signal(libc::SIGTERM);
    }

    /// Kills it, woken first: a process stopped with SIGSTOP holds a SIGTERM until then.
    pub fn kill(&self) {
        self.signal(libc::SIGCONT);
        self.signal(libc::SIGKILL);
    }

    /// How it ended, if it has.
    pub fn try_wait(&mut self) -> anyhow::Result<Option<Exit>> {
        Ok(self.child.try_wait()?.map(Exit::of))
    }

    /// Waits for it to end.
    pub fn wait(&mut self) -> anyhow::Result<Exit> {
        Ok(Exit::of(self.child.wait()?))
    }

    /// Gives it `grace` to end by itself, then asks it to stop and gives it `term`, then
    /// kills it; how it ended.
    pub fn stop(&mut self, grace: Duration, term: Duration) -> anyhow::Result<Exit> {
        if let Some(exit) = self.wait_up_to(grace)? {
            return Ok(exit);
        }
        self.ask_to_stop();
        if let Some(exit) = self.wait_up_to(term)? {
            return Ok(exit);
        }
        self.kill();
        self.wait()
    }

    fn wait_up_to(&mut self, limit: Duration) -> anyhow::Result<Option<Exit>> {
        let start = Instant::now();
        loop {
            if let Some(exit) = self.try_wait()? {
                return Ok(Some(exit));
            }
            if start.elapsed() >= limit {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_that_ignores_sigterm_is_killed_and_its_exit_named() {
        let log = std::env::temp_dir().join(format!("lab-process-{}.log", std::process::id()));
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "trap '' TERM; echo up; sleep 30"]);
        let mut p = Process::start(cmd, &log, &log).unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let exit = p
            .stop(Duration::from_millis(100), Duration::from_millis(300))
            .unwrap();
        assert_eq!(exit, Exit(128 + libc::SIGKILL));
        assert_eq!(exit.to_string(), "exit 137, signal 9");
        assert_eq!(std::fs::read_to_string(&log).unwrap(), "up\n");
        std::fs::remove_file(&log).unwrap();
    }
}
