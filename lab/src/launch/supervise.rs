//! The processes of a launch, started and watched until the run ends: a dead actor is
//! restarted as a new generation (fresh seed streams; its unfinished episode never reached
//! replay); a dead replay, learner or bridge stops the run, named with its exit and last log
//! lines; SIGINT, SIGTERM and SIGHUP stop it cleanly (the learner saves), and a learner
//! that does not stop within a minute of being asked is killed.

use super::follow::Follower;
use super::plan::{Bridge, Plan};
use super::process::{sibling, Exit, Process};
use std::io::Write;
use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How often a dead actor is restarted before its death stops the run.
const MAX_RESTARTS: u32 = 5;
/// How long the learner has to stop once asked.
const STOP_LIMIT: Duration = Duration::from_secs(60);

/// What a process of the launch is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Replay,
    Learner,
    Actor(u32),
    Bridge,
}

/// One process of the launch and what it has been through.
struct Slot {
    role: Role,
    name: String,
    generation: u32,
    restarts: u32,
    log: PathBuf,
    /// `None` once it ended and was accounted for.
    process: Option<Process>,
}

/// A launch in progress.
struct Launch<'a> {
    plan: &'a Plan,
    launch: String,
    lock_fd: i32,
    slots: Vec<Slot>,
}

impl Launch<'_> {
    /// The command of process `role` (generation `generation`).
    fn command(&self, role: Role, generation: u32) -> anyhow::Result<Command> {
        let p = self.plan;
        let binary = match role {
            Role::Replay => "replay",
            Role::Learner => "learner",
            Role::Actor(_) => "actor",
            Role::Bridge => "bridge",
        };
        let mut cmd = Command::new(sibling(binary)?);
        cmd.arg("run")
            .args(p.config_flags())
            .args(["--launch", &self.launch]);
        match role {
            Role::Replay => {
                cmd.args(p.resume.then_some("--resume"));
            }
            Role::Learner => {
                cmd.args(p.resume.then_some("--resume"))
                    .arg("--json")
                    .args(["--run-lock-fd", &self.lock_fd.to_string()]);
            }
            Role::Actor(i) => {
                cmd.args(["--actor", &i.to_string()])
                    .args(["--generation", &generation.to_string()]);
            }
            Role::Bridge => {
                let (side, flag, endpoint) = match &p.bridge {
                    Bridge::Listen(e) => ("learner", "--listen", e),
                    Bridge::Connect(e) => ("actors", "--connect", e),
                    Bridge::None => anyhow::bail!("a bridge on a launch of one host"),
                };
                cmd.args(["--side", side, "--host", &p.host, flag, endpoint]);
            }
        }
        Ok(cmd)
    }

    /// Starts process `role`: its stdout appended to `logs/<name>.out`, its stderr to
    /// `logs/<name>.log` (`<name>.g<n>` for a restarted actor's generation n).
    fn start(&mut self, role: Role, generation: u32) -> anyhow::Result<()> {
        let name = match role {
            Role::Replay => "replay".to_string(),
            Role::Learner => "learner".to_string(),
            Role::Actor(i) => format!("actor-{i}"),
            Role::Bridge => "bridge".to_string(),
        };
        let file = match generation {
            0 => name.clone(),
            g => format!("{name}.g{g}"),
        };
        let logs = self.plan.run_dir.join("logs");
        let log = logs.join(format!("{file}.log"));
        let process = Process::start(
            self.command(role, generation)?,
            &logs.join(format!("{file}.out")),
            &log,
        )?;
        let slot = Slot {
            role,
            name,
            generation,
            restarts: 0,
            log,
            process: Some(process),
        };
        match self.slots.iter_mut().find(|s| s.role == role) {
            Some(old) => {
                let restarts = old.restarts + 1;
                *old = slot;
                old.restarts = restarts;
            }
            None => self.slots.push(slot),
        }
        Ok(())
    }

    /// Asks every running process to stop (each saves what it has and exits).
    fn stop_all(&self) {
        for p in self.slots.iter().filter_map(|s| s.process.as_ref()) {
            p.ask_to_stop();
        }
    }

    /// The process whose end ends the run here: the learner, or on an actors' host the
    /// bridge (it ends on the learner's shutdown).
    fn ender(&self) -> Role {
        match self.plan.bridge {
            Bridge::Connect(_) => Role::Bridge,
            _ => Role::Learner,
        }
    }
}

/// Says why a process that stopped the run did: its exit and the end of its log (and a
/// full disk, which also silences the process's own log).
fn died(slot: &Slot, exit: Exit, run_dir: &std::path::Path) {
    if slot.role == Role::Learner && exit == Exit(130) {
        eprintln!(
            "learner stopped before the end (exit 130; it saved the run as it stood): stopping the run"
        );
        return;
    }
    let verb = if exit.signal().is_some() {
        "died"
    } else {
        "failed"
    };
    eprintln!(
        "{} {verb} ({exit}): stopping the run; the end of {}:",
        slot.name,
        slot.log.display()
    );
    let text = std::fs::read_to_string(&slot.log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    for line in &lines[lines.len().saturating_sub(5)..] {
        eprintln!("  {line}");
    }
    if let Some(free) = free_kib(run_dir).filter(|&f| f < 1024) {
        eprintln!(
            "  the disk of {} has {free} KiB free (No space left on device): free space, then go on with the last checkpoint",
            run_dir.display()
        );
    }
}

/// The KiB free to unprivileged users on the file system of `dir`.
fn free_kib(dir: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs(3) on a NUL-terminated path into a zeroed struct this function owns.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(path.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some(st.f_bavail as u64 * st.f_frsize as u64 / 1024)
}

/// Starts the launch of `plan` (the run directory locked, its lock shared as `lock_fd`)
/// and supervises it to its end; its exit code (0, 1 after a failure, 130 after a signal).
pub fn run(plan: &Plan, launch: String, lock_fd: i32) -> anyhow::Result<u8> {
    let stop = common::signals::termination_flag()?;
    let logs = plan.run_dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    // Logs are appended to on resume: follow only this launch's part.
    let followed = logs.join(match plan.bridge {
        Bridge::Connect(_) => "bridge.log",
        _ => "learner.log",
    });
    let from = std::fs::metadata(&followed).map_or(0, |m| m.len());
    let mut l = Launch {
        plan,
        launch,
        lock_fd,
        slots: Vec::new(),
    };
    let what = match &plan.bridge {
        Bridge::Connect(endpoint) => {
            l.start(Role::Bridge, 0)?;
            format!(
                "the bridge to {endpoint} and {} of {} actor(s)",
                plan.here.len(),
                plan.generations.len()
            )
        }
        _ => {
            l.start(Role::Replay, 0)?;
            l.start(Role::Learner, 0)?;
            format!(
                "replay, learner and {} of {} actor(s)",
                plan.here.len(),
                plan.generations.len()
            )
        }
    };
    for &i in &plan.here {
        l.start(Role::Actor(i), plan.generations[i as usize])?;
    }
    let what = match &plan.bridge {
        Bridge::Listen(endpoint) => {
            l.start(Role::Bridge, 0)?;
            format!("{what}, and the bridge on {endpoint}")
        }
        _ => what,
    };
    eprintln!(
        "run {} (launch {}, host {}): {what} {}; logs in {}",
        plan.run_id,
        l.launch,
        plan.host,
        if plan.resume { "resumed" } else { "started" },
        logs.display()
    );
    let ender = l.ender();
    let ender_pid = l
        .slots
        .iter()
        .find(|s| s.role == ender)
        .and_then(|s| s.process.as_ref())
        .map(Process::pid);
    let follower = Follower::start(
        &plan.run_dir,
        &followed,
        from,
        ender == Role::Learner,
        ender_pid,
    );

    let mut interrupted = false;
    let mut failed = false;
    let mut stopping_since: Option<Instant> = None;
    let mut killed = false;
    let mut ender_exit = None;
    while ender_exit.is_none() {
        if stop.load(Ordering::Relaxed) && !interrupted {
            interrupted = true;
            let _ = writeln!(
                std::io::stderr(),
                "stopping: the learner saves the run as it stands"
            );
            stopping_since.get_or_insert_with(Instant::now);
            l.stop_all();
        }
        for k in 0..l.slots.len() {
            let Some(process) = l.slots[k].process.as_mut() else {
                continue;
            };
            let Some(exit) = process.try_wait()? else {
                continue;
            };
            l.slots[k].process = None;
            if l.slots[k].role == ender {
                ender_exit = Some(exit);
                continue;
            }
            if exit.success() || stopping_since.is_some() {
                continue;
            }
            let slot = &l.slots[k];
            match slot.role {
                Role::Actor(i) if slot.restarts < MAX_RESTARTS => {
                    let generation = slot.generation + 1;
                    eprintln!(
                        "{} died ({exit}): restarting it (generation {generation})",
                        slot.name
                    );
                    l.start(Role::Actor(i), generation)?;
                }
                _ => {
                    died(slot, exit, &plan.run_dir);
                    failed = true;
                    stopping_since.get_or_insert_with(Instant::now);
                    l.stop_all();
                }
            }
        }
        if ender_exit.is_some() {
            break;
        }
        // A learner stopped with SIGSTOP, or hung, is killed (woken first: it holds a
        // TERM while stopped).
        if stopping_since.is_some_and(|t| t.elapsed() > STOP_LIMIT) && !killed {
            eprintln!("the learner did not stop within 60 s of being asked (stopped or stalled?): killing it; the run stays as its last checkpoint left it");
            let ender_slot = l.slots.iter().find(|s| s.role == ender);
            if let Some(p) = ender_slot.and_then(|s| s.process.as_ref()) {
                p.kill();
            }
            killed = true;
            failed = true;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let exit = ender_exit.expect("the loop ends when the ender does");
    if !exit.success() && stopping_since.is_none() {
        let slot = l
            .slots
            .iter()
            .find(|s| s.role == ender)
            .expect("the ender's slot");
        died(slot, exit, &plan.run_dir);
        failed = true;
        l.stop_all();
    }
    // The others exit on the learner's shutdown; give them a moment, then make sure.
    for slot in &mut l.slots {
        let Some(mut process) = slot.process.take() else {
            continue;
        };
        let exit = process.stop(Duration::from_secs(5), Duration::from_secs(3))?;
        if exit.success() || failed || interrupted {
            continue;
        }
        if matches!(slot.role, Role::Actor(_)) {
            // The learner has saved the run: an actor lost at shutdown loses nothing.
            eprintln!(
                "{} exited with {} after the run ended (nothing lost): see {}",
                slot.name,
                exit.0,
                slot.log.display()
            );
        } else {
            eprintln!("{} failed ({exit}): see {}", slot.name, slot.log.display());
            failed = true;
        }
    }
    follower.finish();
    summary(plan, interrupted || failed);
    Ok(if failed {
        1
    } else if interrupted {
        130
    } else {
        0
    })
}

/// The run's counters and where its results are, on stdout; a stdout gone with the
/// terminal's Ctrl-C (`| tee log`: tee dies too) gets them on stderr instead.
fn summary(plan: &Plan, stopped_early: bool) {
    let dir = &plan.run_dir;
    let mut lines = Vec::new();
    let counters =
        |name: &str| std::fs::read_to_string(dir.join("counters").join(format!("{name}.json")));
    if let Ok(learner) = counters("learner") {
        lines.push(format!("learner: {}", learner.trim()));
        lines.push(format!(
            "replay:  {}",
            counters("replay").unwrap_or_default().trim()
        ));
    }
    lines.push(format!("results in {}", dir.display()));
    if stopped_early && dir.join("checkpoints/latest").exists() {
        lines.push(format!(
            "go on with: deploy/local.sh --resume {}",
            dir.display()
        ));
    }
    for line in lines {
        if writeln!(std::io::stdout(), "{line}").is_err() {
            let _ = writeln!(std::io::stderr(), "{line}");
        }
    }
}
