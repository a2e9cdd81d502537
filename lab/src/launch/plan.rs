//! What a launch starts, checked before anything is: the flags of `lab launch` (those of
//! `deploy/local.sh`) lowered into one [`Plan`]. Bad input is an error naming the flag or
//! key (exit 2) with nothing started or written.

use common::cli::BadInput;
use common::Config;
use std::path::{Path, PathBuf};

/// The flags of `lab launch` (`deploy/local.sh` passes its own through).
#[derive(Clone, Debug, clap::Args)]
pub struct LaunchArgs {
    /// Actors (default 1; on --resume, the run's; across hosts, those of all hosts).
    #[arg(value_name = "N")]
    pub actors: Option<u32>,
    /// Config file [default: the learnable profile's Pick-and-Lift EBE-AC, shortened to
    /// 50,000 env steps].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config value, e.g. --set train.total_env_steps=200000 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The run directory's name under --runs [default: <config dir>-<config name>-<time>].
    #[arg(long, value_name = "ID", allow_hyphen_values = true)]
    pub run_id: Option<String>,
    /// Go on with the stopped run in this directory from its latest checkpoint (its
    /// config.toml plus any --set, e.g. a larger train.total_env_steps).
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// The actor indices this host runs, e.g. 0 or 1,2 [default: all N].
    #[arg(long = "actors", value_name = "LIST", value_delimiter = ',')]
    pub here: Vec<u32>,
    /// This host runs replay and the learner, and a bridge listening on this Zenoh
    /// endpoint (e.g. tcp/0.0.0.0:7447) for the actors' hosts.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<String>,
    /// This host runs only the actors of --actors and a bridge connecting to the
    /// learner's host at this endpoint; the launch ends when that bridge does.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// This host's name in the bridge's messages [default: the hostname].
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
    /// Where run directories go [default: <project>/runs].
    #[arg(long, value_name = "DIR")]
    pub runs: Option<PathBuf>,
    /// The project directory (its configs/ and runs/); deploy/local.sh passes its own.
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub project: PathBuf,
}

/// The bridge of this host, if the run spans hosts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Bridge {
    /// One host: no bridge.
    None,
    /// The learner's host: replay, the learner and a bridge listening here.
    Listen(String),
    /// An actors' host: its actors and a bridge connecting there.
    Connect(String),
}

/// A launch, checked: what to start, and where.
#[derive(Clone, Debug)]
pub struct Plan {
    pub run_id: String,
    pub run_dir: PathBuf,
    /// The config file every process loads, and every override it gets (`--set`).
    pub config: PathBuf,
    pub sets: Vec<String>,
    pub resume: bool,
    /// The generation each of the run's actors goes on with (0 for a new run).
    pub generations: Vec<u32>,
    /// The actors this host runs.
    pub here: Vec<u32>,
    pub bridge: Bridge,
    pub host: String,
}

fn bad(message: String) -> anyhow::Error {
    BadInput(message).into()
}

/// `path` made absolute against the current directory (it need not exist).
fn absolute(path: &Path) -> anyhow::Result<PathBuf> {
    Ok(std::path::absolute(path)?)
}

impl Plan {
    /// Checks `a` and the run directory it names; writes nothing.
    pub fn of(a: &LaunchArgs) -> anyhow::Result<Self> {
        let project = absolute(&a.project)?;
        let mut sets = a.set.clone();
        let (config, run_id, runs) = match &a.resume {
            Some(dir) => {
                if a.config.is_some() || a.run_id.is_some() {
                    return Err(bad(
                        "--resume takes the run's own config and id (no --config, --run-id)".into(),
                    ));
                }
                if !dir.join("config.toml").is_file() {
                    return Err(bad(format!(
                        "--resume {}: expected a run directory with config.toml",
                        dir.display()
                    )));
                }
                let dir = dir.canonicalize()?;
                let id = dir.file_name().map(|n| n.to_string_lossy().into_owned());
                let runs = dir.parent().map(Path::to_path_buf);
                match (id, runs) {
                    (Some(id), Some(runs)) => (dir.join("config.toml"), id, runs),
                    _ => {
                        return Err(bad(format!(
                            "--resume {}: not a run directory",
                            dir.display()
                        )))
                    }
                }
            }
            None => {
                let config = match &a.config {
                    Some(c) => absolute(c)?,
                    None => {
                        let c = project.join("configs/learnable/pick-and-lift/ebe_ac.toml");
                        eprintln!(
                            "no --config: {}, shortened to 50,000 env steps (--set train.total_env_steps=... for more)",
                            c.display()
                        );
                        sets.insert(0, "train.total_env_steps=50000".into());
                        c
                    }
                };
                let id = match &a.run_id {
                    Some(id) => id.clone(),
                    None => default_run_id(&config),
                };
                let runs = match &a.runs {
                    Some(r) => absolute(r)?,
                    None => project.join("runs"),
                };
                (config, id, runs)
            }
        };
        let bridge = match (&a.listen, &a.connect) {
            (Some(_), Some(_)) => return Err(bad("--listen and --connect: a host is either the learner's (--listen) or an actors' host (--connect)".into())),
            (Some(l), None) => Bridge::Listen(l.clone()),
            (None, Some(c)) => Bridge::Connect(c.clone()),
            (None, None) => Bridge::None,
        };
        if a.resume.is_some() && bridge != Bridge::None {
            return Err(bad("--resume across hosts is not supported yet: resume the run on one host (deploy/local.sh N --resume DIR runs all N actors here)".into()));
        }
        if matches!(bridge, Bridge::Connect(_)) && a.here.is_empty() {
            return Err(bad(
                "--connect needs --actors LIST: the actor indices this host runs".into(),
            ));
        }
        if let Some(n) = a.actors {
            sets.push(format!("runtime.actors={n}"));
        }
        if runs.exists() && !runs.is_dir() {
            return Err(bad(format!(
                "{}: exists and is not a directory (runs go there)",
                runs.display()
            )));
        }
        // The project's iceoryx2 config first, so that a --set can name another.
        let iceoryx2 = project.join("configs/iceoryx2.toml");
        let sets: Vec<String> = std::iter::once(format!(
            "runtime.iceoryx2_config=\"{}\"",
            iceoryx2.display()
        ))
        .chain(sets)
        .chain([
            format!("runtime.run_id=\"{run_id}\""),
            format!("train.runs_dir=\"{}\"", runs.display()),
        ])
        .collect();
        let cfg = Config::load(Some(&config), &sets)?;
        // What the processes load next: the iceoryx2 config, before any file is written.
        common::ipc::setup(Path::new(&cfg.runtime.iceoryx2_config)).map_err(|e| {
            bad(format!(
                "runtime.iceoryx2_config {:?} (the iceoryx2 config of distributed runs): {e}",
                cfg.runtime.iceoryx2_config
            ))
        })?;
        let run_dir = runs.join(&run_id);
        let actors = cfg.runtime.actors;
        let generations = if a.resume.is_some() {
            // A live run is not resumable: its owner is the only one who may go on with it.
            common::run_lock::lock(&run_dir)?;
            let checkpoint = learner::runtime::read_checkpoint(&cfg, &run_dir)?;
            checkpoint.state.cut.generations[..actors as usize].to_vec()
        } else {
            if run_dir.join("config.toml").exists() {
                return Err(bad(format!(
                    "{}: a run with this id exists: choose another --run-id, or go on with it: --resume {}",
                    run_dir.display(),
                    run_dir.display()
                )));
            }
            if !learner::run_dir::reusable(&run_dir) {
                return Err(bad(format!(
                    "{}: exists and holds files that are not a run's: nothing is overwritten (choose another --run-id)",
                    run_dir.display()
                )));
            }
            vec![0; actors as usize]
        };
        if let Some(i) = a.here.iter().find(|&&i| i >= actors) {
            return Err(bad(format!(
                "--actors: actor {i}, but the run has {actors} actor(s) (N, or runtime.actors)"
            )));
        }
        let here = if a.here.is_empty() {
            (0..actors).collect()
        } else {
            a.here.clone()
        };
        let host = match &a.host {
            Some(h) => h.clone(),
            None => hostname(),
        };
        Ok(Self {
            run_id,
            run_dir,
            config,
            sets,
            resume: a.resume.is_some(),
            generations,
            here,
            bridge,
            host,
        })
    }
}

/// `<config's directory>-<config's name>-<local time>`, e.g.
/// `pick-and-lift-ebe_ac-20261225-041500`.
fn default_run_id(config: &Path) -> String {
    let name =
        |p: Option<&std::ffi::OsStr>| p.map_or(String::new(), |s| s.to_string_lossy().into_owned());
    let dir = name(config.parent().and_then(Path::file_name));
    let stem = name(config.file_stem());
    format!("{dir}-{stem}-{}", local_time())
}

/// The local time as `YYYYmmdd-HHMMSS`.
pub fn local_time() -> String {
    // SAFETY: time(2) and localtime_r(3) into a zeroed struct this function owns.
    unsafe {
        let t = libc::time(std::ptr::null_mut());
        let mut tm: libc::tm = std::mem::zeroed();
        libc::localtime_r(&t, &mut tm);
        format!(
            "{:04}{:02}{:02}-{:02}{:02}{:02}",
            tm.tm_year + 1900,
            tm.tm_mon + 1,
            tm.tm_mday,
            tm.tm_hour,
            tm.tm_min,
            tm.tm_sec
        )
    }
}

/// This machine's hostname (`localhost` if it has none).
fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname(2) into a buffer of the length given.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    match std::str::from_utf8(&buf[..end]) {
        Ok(h) if ok && !h.is_empty() => h.to_string(),
        _ => "localhost".into(),
    }
}

impl Plan {
    /// The config flags every process of the launch gets: `--config F --set k=v ...`.
    pub fn config_flags(&self) -> Vec<String> {
        let mut flags = vec!["--config".to_string(), self.config.display().to_string()];
        for s in &self.sets {
            flags.extend(["--set".to_string(), s.clone()]);
        }
        flags
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_run_id_names_the_config_and_the_time() {
        let id = default_run_id(Path::new("/x/configs/pick-and-lift/sac.toml"));
        assert!(id.starts_with("pick-and-lift-sac-20"), "{id}");
        assert_eq!(id.len(), "pick-and-lift-sac-".len() + 15, "{id}");
        common::config::check_run_id(&id).unwrap();
    }
}
