//! Where a run's full checkpoints live: `<run dir>/checkpoints/<episodes>/` (the learner's
//! `learner.safetensors` and `resume.json`, replay's `replay.bin`), and
//! `checkpoints/latest`, which names the newest complete one. A checkpoint only becomes
//! `latest` once all its files are written, so a crash mid-checkpoint leaves the previous
//! one in force.
//!
//! Each checkpoint records the SHA-256 of its files in `SHA256SUMS` (the format of
//! `sha256sum`, so `sha256sum -c` checks it too), and a run's final
//! `checkpoint.safetensors` has its `checkpoint.safetensors.sha256`: a file that changed
//! after it was written is refused on resume and on evaluation, and so is one whose list
//! is missing, unless the user accepts it (`--unverified`, [`accept_unverified`]).

use crate::cli::BadInput;
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// The checksum list of a full checkpoint directory.
pub const SUMS: &str = "SHA256SUMS";

/// A compacted checkpoint's replay (`learner compact`): the episodes' actions, in place of
/// its `replay.bin`.
pub const COMPACTED_REPLAY: &str = "replay.log.gz";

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

/// Removes the checkpoint after `episodes` of the run in `run_dir` unless it became
/// `latest`: one whose writing failed (a full disk) is not a checkpoint, and nothing of it
/// stays; `latest` still names the last good one.
pub fn discard_unfinished(run_dir: &Path, episodes: u64) {
    let dir = dir(run_dir, episodes);
    if latest(run_dir).ok().as_deref() != Some(dir.as_path()) {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Makes the checkpoint after `episodes` the latest (atomically) and deletes all but the
/// newest `keep` checkpoints.
pub fn commit(run_dir: &Path, episodes: u64, keep: usize) -> std::io::Result<()> {
    let root = run_dir.join("checkpoints");
    let name = format!("{episodes:010}");
    crate::files::write_whole(&root.join("latest"), name.as_bytes())?;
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

/// The SHA-256 of the file at `path`, in hex.
pub fn sha256(path: &Path) -> std::io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let mut hash = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hash.update(&buf[..n]);
    }
    Ok(hash.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Writes the checksum list `list` of `files` (names relative to the list's directory),
/// atomically.
pub fn write_sums(list: &Path, files: &[&str]) -> std::io::Result<()> {
    let dir = list.parent().unwrap_or(Path::new("."));
    let mut text = String::new();
    for name in files {
        text += &format!("{}  {name}\n", sha256(&dir.join(name))?);
    }
    crate::files::write_whole(list, text.as_bytes())
}

/// Whether a checkpoint without its checksum list is used anyway (with a warning).
static UNVERIFIED_ACCEPTED: AtomicBool = AtomicBool::new(false);

/// Has this process use checkpoints whose checksum list is missing (the commands'
/// `--unverified`): a deleted list no longer hides a changed file by default.
pub fn accept_unverified(yes: bool) {
    UNVERIFIED_ACCEPTED.store(yes, Ordering::Relaxed);
}

/// Checks a final checkpoint `file` against the `<file>.sha256` beside it: bad input
/// naming it if it changed, or if there is none (unless [`accept_unverified`]).
pub fn verify_beside(file: &Path) -> Result<(), BadInput> {
    require_sums(&PathBuf::from(format!("{}.sha256", file.display())))
}

/// [`verify_sums`], with a missing list bad input too (naming it and `--unverified`)
/// unless [`accept_unverified`], then only a warning.
pub fn require_sums(list: &Path) -> Result<(), BadInput> {
    if verify_sums(list)? {
        return Ok(());
    }
    if UNVERIFIED_ACCEPTED.load(Ordering::Relaxed) {
        tracing::warn!(list = %list.display(), "no checksum list: used unverified (--unverified)");
        return Ok(());
    }
    Err(BadInput(format!(
        "{}: missing, so nothing tells whether the checkpoint changed after it was written; \
         --unverified uses it anyway",
        list.display()
    )))
}

/// Checks every file named in the checksum list `list`; `Ok(false)` if there is no list
/// (written before checksums were recorded), bad input naming the file that is missing
/// or has changed.
pub fn verify_sums(list: &Path) -> Result<bool, BadInput> {
    let text = match std::fs::read_to_string(list) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
        Err(e) => return Err(BadInput(format!("{}: {e}", list.display()))),
    };
    let dir = list.parent().unwrap_or(Path::new("."));
    for line in text.lines() {
        let (want, name) = line.split_once("  ").ok_or_else(|| {
            BadInput(format!(
                "{}: expected `<sha256>  <file>` lines, found {line:?}",
                list.display()
            ))
        })?;
        let path = dir.join(name);
        let got = sha256(&path).map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
        if got != want {
            return Err(BadInput(format!(
                "{}: checksum mismatch (the file changed after it was written; {} records {want}, the file has {got})",
                path.display(),
                list.display()
            )));
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_or_missing_file_fails_its_checksum() {
        let dir = std::env::temp_dir().join(format!("sums-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let list = dir.join(SUMS);
        assert!(!verify_sums(&list).unwrap(), "no list: nothing recorded");
        std::fs::write(dir.join("a.bin"), vec![7u8; 3000]).unwrap();
        std::fs::write(dir.join("b.json"), "{}").unwrap();
        write_sums(&list, &["a.bin", "b.json"]).unwrap();
        assert!(verify_sums(&list).unwrap());
        let mut bytes = std::fs::read(dir.join("a.bin")).unwrap();
        bytes[1234] ^= 1;
        std::fs::write(dir.join("a.bin"), bytes).unwrap();
        let err = verify_sums(&list).unwrap_err().0;
        assert!(
            err.contains("a.bin") && err.contains("checksum mismatch"),
            "{err}"
        );
        std::fs::remove_file(dir.join("a.bin")).unwrap();
        assert!(verify_sums(&list).unwrap_err().0.contains("a.bin"));
        assert_eq!(
            sha256(&dir.join("b.json")).unwrap(),
            "44136fa355b3678a1146ad16f7e8649e94fb4fc21fe77e8310c060f61caaff8a"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
