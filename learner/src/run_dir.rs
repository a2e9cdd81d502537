//! A run's directory: made new (and owned, `common::run_lock`) with its `config.toml`, and
//! the config a resumption goes on with.

use common::cli::BadInput;
use common::Config;
use std::path::{Path, PathBuf};

/// A new run directory under `cfg.train.runs_dir`, owned by this process
/// (`common::run_lock`); refuses to reuse a non-empty one.
pub fn create_run_dir(cfg: &Config, run_id: Option<&str>) -> anyhow::Result<PathBuf> {
    let id = match run_id {
        Some(id) => {
            common::config::check_run_id(id)
                .map_err(|want| BadInput(format!("--run-id {id:?}: expected {want}")))?;
            id.to_string()
        }
        None => {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            format!(
                "{}-{}-s{}-{t}",
                cfg.run.task.name(),
                cfg.algo.method.name(),
                cfg.run.seed
            )
        }
    };
    let runs = Path::new(&cfg.train.runs_dir);
    if runs.exists() && !runs.is_dir() {
        return Err(BadInput(format!(
            "train.runs_dir {}: exists and is not a directory",
            runs.display()
        ))
        .into());
    }
    let dir = runs.join(id);
    // A launcher may have made the directory for its lock and the processes' logs; anything
    // else in it is someone's (a run, or files put there by hand) and stays as it is.
    if !reusable(&dir) {
        return Err(common::cli::BadInput(format!(
            "run directory {} exists and is not empty: nothing is overwritten (choose another run id)",
            dir.display()
        ))
        .into());
    }
    std::fs::create_dir_all(&dir).map_err(|e| {
        BadInput(format!(
            "train.runs_dir {}: cannot create the run directory {}: {e}",
            runs.display(),
            dir.display()
        ))
    })?;
    common::run_lock::lock(&dir)?;
    let config = dir.join("config.toml");
    std::fs::write(&config, cfg.to_toml()).map_err(|e| {
        // No half-written config: the directory stays reusable for the same id.
        let _ = std::fs::remove_file(&config);
        anyhow::anyhow!("{}: {e}", config.display())
    })?;
    Ok(dir)
}

/// Whether `dir` is missing or holds no data a run would overwrite: no file (or link to
/// one) outside what a launch makes before the learner does (its `.lock`, the processes'
/// `logs/`, and `counters/`, which replay and the actors write from their start); empty
/// directories and links to devices may be there.
pub fn reusable(dir: &Path) -> bool {
    fn holds_data(path: &Path, top: bool) -> bool {
        let Ok(entries) = std::fs::read_dir(path) else {
            return path.exists();
        };
        entries.filter_map(Result::ok).any(|e| {
            let name = e.file_name();
            if top
                && [common::run_lock::LOCK_FILE, "logs", "counters"]
                    .contains(&&*name.to_string_lossy())
            {
                return false;
            }
            let p = e.path();
            match std::fs::symlink_metadata(&p) {
                Ok(m) if m.is_dir() => holds_data(&p, false),
                Ok(m) if m.file_type().is_symlink() => p.is_file(),
                Ok(m) => m.is_file(),
                Err(_) => true,
            }
        })
    }
    !holds_data(dir, true)
}

/// The config of the run in `run_dir` (its `config.toml`) with the `--set` overrides of a
/// resumption.
pub fn resume_config(run_dir: &Path, set: &[String]) -> anyhow::Result<Config> {
    Ok(Config::load(Some(&run_dir.join("config.toml")), set)?)
}

/// On resuming the run in `run_dir`: `config.toml` becomes the config resumed with (when
/// `--set` changed it, the earlier one is kept as `config.<n>.toml`).
pub(crate) fn record_config(cfg: &Config, run_dir: &Path) -> anyhow::Result<()> {
    let path = run_dir.join("config.toml");
    let text = cfg.to_toml();
    if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
        let kept = (1..)
            .map(|n| run_dir.join(format!("config.{n}.toml")))
            .find(|p| !p.exists())
            .expect("a free name");
        if path.exists() {
            std::fs::rename(&path, &kept)?;
        }
        std::fs::write(&path, text)?;
    }
    Ok(())
}
