//! The run configuration: one typed struct, read from a TOML file in `configs/` and
//! overridden with `--set section.key=value`.
//!
//! Every section rejects unknown keys. Errors name the file (or the `--set` flag), the
//! key and what was expected; binaries turn them into exit code 2 (see [`crate::cli`]).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which environment a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// UR3 picks a cube and carries it to a target (state 55, z 5).
    PickAndLift,
    /// UR3 grasps a stick and drags a cube with it to a target (state 68, z 7).
    PickAndDrag,
    /// The classic torque-limited pendulum swing-up (state 3, action 1).
    Pendulum,
}

impl Task {
    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::PickAndLift => "pick-and-lift",
            Task::PickAndDrag => "pick-and-drag",
            Task::Pendulum => "pendulum",
        }
    }
}

/// The whole configuration of a run; each field is one TOML section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub run: RunConfig,
    pub env: EnvConfig,
}

/// What to run and with which master seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// The master seed: every other random stream is derived from it.
    pub seed: u64,
    pub task: Task,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            task: Task::PickAndLift,
        }
    }
}

/// Simulation settings shared by the UR3 tasks (Pendulum has its own fixed dynamics).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Episode time limit in env steps (paper B.3: 100). Reaching it is a truncation.
    pub max_steps: u32,
    /// Simulated seconds per env step (R: 0.05 s, a 20 Hz controller).
    pub control_dt: f32,
    /// Physics substeps per env step (R: 4, i.e. 80 Hz: the fewest that keep the
    /// expert's success rates and the grasp, see the README's env benchmark).
    pub substeps: u32,
    /// Rapier solver iterations per substep (R: 4; 2 are 40 % faster but let a held cube slip; the
    /// multibody's mass matrix, not the contacts, dominates the cost).
    pub solver_iterations: u32,
    /// Force limit of each finger's prismatic motor, N (R: 5 N; 1 N is the Coulomb minimum
    /// for the 0.1 kg cube at friction 1).
    pub finger_force: f32,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            max_steps: 100,
            control_dt: 0.05,
            substeps: 4,
            solver_iterations: 4,
            finger_force: 5.0,
        }
    }
}

/// A configuration that cannot be used; every variant names where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}: not valid TOML: {message}")]
    Syntax { file: PathBuf, message: String },
    #[error("--set {arg:?}: expected KEY=VALUE with a dotted key, e.g. env.substeps=8")]
    SetSyntax { arg: String },
    #[error("{origin}: key `{key}`: {message}")]
    Invalid {
        origin: String,
        key: String,
        message: String,
    },
}

impl Config {
    /// Reads `file` (or starts from the defaults), applies the `--set` overrides in
    /// order, and checks the result.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Config, ConfigError> {
        let origin = file.map_or_else(|| "defaults".to_string(), |f| f.display().to_string());
        let mut table = match file {
            Some(f) => read_table(f)?,
            None => toml::Table::new(),
        };
        let mut set_keys = Vec::new();
        for arg in sets {
            set_keys.push(apply_set(&mut table, arg)?);
        }
        let config: Config =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                let key = e.path().to_string();
                let origin = if set_keys.iter().any(|k| key.starts_with(k.as_str())) {
                    format!("--set {key}")
                } else {
                    origin.clone()
                };
                ConfigError::Invalid {
                    origin,
                    key,
                    message: e.into_inner().to_string(),
                }
            })?;
        config
            .validate()
            .map_err(|(key, message)| ConfigError::Invalid {
                origin,
                key: key.to_string(),
                message,
            })?;
        Ok(config)
    }

    /// Range checks that types alone cannot express: `(key, expected)` on failure.
    fn validate(&self) -> Result<(), (&'static str, String)> {
        let e = &self.env;
        let check = |ok: bool, key: &'static str, want: &str| {
            if ok {
                Ok(())
            } else {
                Err((key, format!("expected {want}")))
            }
        };
        check(e.max_steps >= 1, "env.max_steps", "an integer >= 1")?;
        check(
            e.control_dt > 0.0 && e.control_dt.is_finite(),
            "env.control_dt",
            "a positive number of seconds",
        )?;
        check(
            (1..=1000).contains(&e.substeps),
            "env.substeps",
            "an integer in 1..=1000",
        )?;
        check(
            (1..=100).contains(&e.solver_iterations),
            "env.solver_iterations",
            "an integer in 1..=100",
        )?;
        check(
            e.finger_force > 0.0 && e.finger_force.is_finite(),
            "env.finger_force",
            "a positive force in N",
        )
    }

    /// The resolved configuration as TOML, e.g. to store it with a run.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Config always serializes")
    }
}

fn read_table(file: &Path) -> Result<toml::Table, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        file: file.to_path_buf(),
        source,
    })?;
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            file: file.to_path_buf(),
            message: e.to_string(),
        })
}

/// Applies one `a.b=value` override; returns the dotted key.
fn apply_set(table: &mut toml::Table, arg: &str) -> Result<String, ConfigError> {
    let bad = || ConfigError::SetSyntax {
        arg: arg.to_string(),
    };
    let (key, raw) = arg.split_once('=').ok_or_else(bad)?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(bad());
    }
    // A TOML literal (number, bool, "string", [list]); anything else is a bare string.
    let value = format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
    let (last, sections) = parts.split_last().ok_or_else(bad)?;
    let mut node = table;
    for section in sections {
        let entry = node
            .entry(section.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(ConfigError::Invalid {
                    origin: format!("--set {key}"),
                    key: section.to_string(),
                    message: "is a value, not a section".to_string(),
                })
            }
        };
    }
    node.insert(last.to_string(), value);
    Ok(key.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> tempfile_lite::TempFile {
        tempfile_lite::TempFile::new(text)
    }

    /// A minimal temp file helper, so the tests need no extra crate.
    mod tempfile_lite {
        pub struct TempFile(pub std::path::PathBuf);
        impl TempFile {
            pub fn new(text: &str) -> Self {
                use std::sync::atomic::{AtomicU32, Ordering};
                static N: AtomicU32 = AtomicU32::new(0);
                let p = std::env::temp_dir().join(format!(
                    "cfgtest-{}-{}.toml",
                    std::process::id(),
                    N.fetch_add(1, Ordering::Relaxed)
                ));
                std::fs::write(&p, text).unwrap();
                TempFile(p)
            }
        }
        impl Drop for TempFile {
            fn drop(&mut self) {
                let _ = std::fs::remove_file(&self.0);
            }
        }
    }

    #[test]
    fn defaults_and_overrides() {
        let f = write("[run]\nseed = 5\ntask = \"pick-and-drag\"\n[env]\nsubsteps = 8\n");
        let c = Config::load(
            Some(&f.0),
            &["env.substeps=10".into(), "run.task=pendulum".into()],
        )
        .unwrap();
        assert_eq!(c.run.seed, 5);
        assert_eq!(c.run.task, Task::Pendulum);
        assert_eq!(c.env.substeps, 10);
        assert_eq!(c.env.max_steps, 100);
        let back: Config = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let f = write("[env]\nsubstep = 8\n");
        let msg = Config::load(Some(&f.0), &[]).unwrap_err().to_string();
        assert!(msg.contains(&f.0.display().to_string()), "{msg}");
        assert!(msg.contains("substep"), "{msg}");
        assert!(msg.contains("substeps"), "lists the expected keys: {msg}");
    }

    #[test]
    fn wrong_type_and_range_name_the_key() {
        let msg = Config::load(None, &["env.substeps=\"many\"".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("--set env.substeps") && msg.contains("u32"),
            "{msg}"
        );
        let msg = Config::load(None, &["env.substeps=0".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("env.substeps") && msg.contains("1..=1000"),
            "{msg}"
        );
        let msg = Config::load(None, &["run.task=juggle".into()])
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("run.task") && msg.contains("pick-and-lift"),
            "{msg}"
        );
    }

    #[test]
    fn bad_files_and_flags() {
        let missing = Config::load(Some(Path::new("/nonexistent/x.toml")), &[]).unwrap_err();
        assert!(matches!(missing, ConfigError::Read { .. }));
        let f = write("[env\n");
        assert!(matches!(
            Config::load(Some(&f.0), &[]).unwrap_err(),
            ConfigError::Syntax { .. }
        ));
        assert!(matches!(
            Config::load(None, &["nodot=1".into()]).unwrap_err(),
            ConfigError::SetSyntax { .. }
        ));
    }
}
