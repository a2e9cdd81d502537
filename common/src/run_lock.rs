//! One owner per run directory: an exclusive `flock(2)` on `<run dir>/.lock`, held by the
//! process that writes the run until it exits. The kernel drops the lock when its holder
//! dies, so a `kill -9` never leaves a stale lock behind.
//!
//! A launcher that starts several processes for one run takes the lock itself and passes
//! the descriptor down ([`share`], `--run-lock-fd`); a process that inherits it owns the
//! run too ([`inherit`]).

use crate::cli::BadInput;
use anyhow::Context;
use std::collections::BTreeMap;
use std::fs::File;
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Mutex;

/// The lock file inside a run directory.
pub const LOCK_FILE: &str = ".lock";

/// A lock descriptor inherited from a launcher (-1: none).
static INHERITED: AtomicI32 = AtomicI32::new(-1);

/// Records that this process inherited descriptor `fd` of a run's lock from its launcher.
pub fn inherit(fd: i32) {
    INHERITED.store(fd, Ordering::Relaxed);
}

/// The descriptor of the lock this process holds on the run in `dir` (after [`lock`]),
/// made inheritable by the processes it starts: they pass it to [`inherit`].
pub fn share(dir: &Path) -> anyhow::Result<i32> {
    let path = dir.join(LOCK_FILE);
    let held = HELD.lock().unwrap_or_else(|e| e.into_inner());
    let Some(Some(file)) = held.get(&path) else {
        anyhow::bail!(
            "{}: this process holds no lock on it to share",
            dir.display()
        );
    };
    let fd = file.as_raw_fd();
    // SAFETY: fcntl(2) on a descriptor this process holds open: clears FD_CLOEXEC only.
    if unsafe { libc::fcntl(fd, libc::F_SETFD, 0) } != 0 {
        return Err(std::io::Error::last_os_error())
            .with_context(|| format!("sharing the lock of {}", dir.display()));
    }
    Ok(fd)
}

/// The locks this process holds, kept open until it exits.
static HELD: Mutex<BTreeMap<PathBuf, Option<File>>> = Mutex::new(BTreeMap::new());

/// Makes this process the owner of the run in `dir` (which must exist), or fails with
/// bad input (exit 2) naming the directory and the holder's pid if another process owns
/// it. Taking a lock this process already holds is a no-op.
pub fn lock(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join(LOCK_FILE);
    let mut held = HELD.lock().unwrap_or_else(|e| e.into_inner());
    if held.contains_key(&path) {
        return Ok(());
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .map_err(|e| {
            BadInput(format!(
                "{}: cannot open the run's lock: {e}",
                path.display()
            ))
        })?;
    if inherited(&file) {
        held.insert(path, None);
        return Ok(());
    }
    // SAFETY: flock(2) on a descriptor this function owns.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let holder = std::fs::read_to_string(&path).unwrap_or_default();
        let holder = holder.trim();
        return Err(BadInput(format!(
            "{}: the run is in use by another process{}; nothing was written (wait for it, or stop it first)",
            dir.display(),
            if holder.is_empty() {
                String::new()
            } else {
                format!(" (pid {holder})")
            }
        ))
        .into());
    }
    file.set_len(0)?;
    std::fs::write(&path, format!("{}\n", std::process::id()))?;
    held.insert(path, Some(file));
    Ok(())
}

/// Whether a launcher handed this process a descriptor locking the same file.
fn inherited(file: &File) -> bool {
    let fd = INHERITED.load(Ordering::Relaxed);
    if fd < 0 {
        return false;
    }
    let Ok(ours) = file.metadata() else {
        return false;
    };
    // SAFETY: fstat(2) on a descriptor number into a zeroed struct; an fd that is not open
    // makes it fail, which is checked.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(fd, &mut st) } != 0 {
        return false;
    }
    st.st_dev == ours.dev() && st.st_ino == ours.ino()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_and_a_dead_one_leaves_no_lock() {
        let dir = std::env::temp_dir().join(format!("ebe-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(LOCK_FILE);
        // Another open file description, as another process would have.
        let other = File::create(&path).unwrap();
        assert_eq!(
            unsafe { libc::flock(other.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) },
            0
        );
        let err = lock(&dir).unwrap_err();
        assert!(err.is::<BadInput>(), "{err:#}");
        assert!(format!("{err}").contains("in use"), "{err}");
        drop(other); // the holder is gone: its lock with it
        lock(&dir).unwrap();
        lock(&dir).unwrap(); // again from the owner: a no-op
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
