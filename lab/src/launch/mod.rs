//! `lab launch` (what `deploy/local.sh` runs): a distributed run on this host. The flags
//! are checked and lowered into a [`Plan`] before anything starts; then the run directory
//! is locked (one launch per run: the lock is this process's, shared with the learner as an
//! inherited descriptor), the launch gets its identity (part of every service name), and
//! [`supervise`] starts replay, the learner, the actors and a bridge and watches them to the
//! run's end. [`process`] is the child process both this and `lab sweep` supervise.

mod follow;
mod plan;
pub mod process;
mod supervise;

pub use follow::Follower;
pub use plan::{local_time, LaunchArgs, Plan};

/// Runs the launch `args` asks for; its exit code (0, 1 after a failure, 130 after a
/// signal; bad input is an error).
pub fn launch(args: &LaunchArgs) -> anyhow::Result<u8> {
    let plan = Plan::of(args)?;
    // Everything checked, nothing written so far. A resumed run was locked by the check.
    std::fs::create_dir_all(&plan.run_dir)?;
    common::run_lock::lock(&plan.run_dir)?;
    let lock_fd = common::run_lock::share(&plan.run_dir)?;
    supervise::run(&plan, launch_id()?, lock_fd)
}

/// A fresh identity for this launch: 8 hex digits from the kernel's random source.
fn launch_id() -> anyhow::Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 4];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}
