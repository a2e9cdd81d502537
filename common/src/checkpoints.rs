//! Where a run's full checkpoints live: `<run dir>/checkpoints/<episodes>/` (the learner's
//! `learner.safetensors` and `resume.json`, replay's `replay.bin`), and
//! `checkpoints/latest`, which names the newest complete one. A checkpoint only becomes
//! `latest` once all its files are written, so a crash mid-checkpoint leaves the previous
//! one in force.

use crate::cli::BadInput;
use std::path::{Path, PathBuf};

/// The directory of the checkpoint taken after `episodes` episodes.
pub fn dir(run_dir: &Path, episodes: u64) -> PathBuf {
    run_dir.join("checkpoints").join(format!("{episodes:010}"))
}

/// The newest complete checkpoint of the run in `run_dir`; bad input if there is none.
pub fn latest(run_dir: &Path) -> Result<PathBuf, BadInput> {
    let pointer = run_dir.join("checkpoints").join("latest");
    let name = std::fs::read_to_string(&pointer).map_err(|e| {
        BadInput(format!(
            "{}: {e}: expected a run directory with a checkpoint (runs/<id>/, written every train.checkpoint_every episodes and at the end)",
            pointer.display()
        ))
    })?;
    let path = run_dir.join("checkpoints").join(name.trim());
    if path.is_dir() {
        Ok(path)
    } else {
        Err(BadInput(format!(
            "{}: names {}, which does not exist",
            pointer.display(),
            path.display()
        )))
    }
}

/// Makes the checkpoint after `episodes` the latest (atomically) and deletes all but the
/// newest `keep` checkpoints.
pub fn commit(run_dir: &Path, episodes: u64, keep: usize) -> std::io::Result<()> {
    let root = run_dir.join("checkpoints");
    let name = format!("{episodes:010}");
    let tmp = root.join("latest.tmp");
    std::fs::write(&tmp, &name)?;
    std::fs::rename(&tmp, root.join("latest"))?;
    let mut all: Vec<String> = std::fs::read_dir(&root)?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.len() == 10 && n.bytes().all(|b| b.is_ascii_digit()))
        .collect();
    all.sort();
    let stale = all.len().saturating_sub(keep.max(1));
    for old in all.iter().take(stale).filter(|n| **n != name) {
        std::fs::remove_dir_all(root.join(old))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latest_names_the_newest_and_old_ones_go() {
        let run = std::env::temp_dir().join(format!("ckpt-test-{}", std::process::id()));
        assert!(latest(&run).unwrap_err().0.contains("latest"));
        for e in [10, 20, 30] {
            std::fs::create_dir_all(dir(&run, e)).unwrap();
            commit(&run, e, 2).unwrap();
            assert_eq!(latest(&run).unwrap(), dir(&run, e));
        }
        assert!(!dir(&run, 10).exists() && dir(&run, 20).exists());
        std::fs::remove_dir_all(&run).unwrap();
    }
}
