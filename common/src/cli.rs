//! Command-line plumbing shared by every binary: the config flags and the exit codes.

use crate::config::{Config, ConfigError};
use std::path::PathBuf;
use std::process::ExitCode;

/// `--config FILE` and repeated `--set section.key=value`, flattened into each subcommand.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ConfigArgs {
    /// TOML config file (see configs/); without it the built-in defaults are used.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config value, e.g. --set env.substeps=8 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// The file plus the overrides, checked.
    pub fn load(&self) -> Result<Config, ConfigError> {
        Config::load(self.config.as_deref(), &self.set)
    }
}

/// What a launcher (`lab launch`) hands each process it starts for a run, flattened into
/// the `run` subcommand of every process: a typed flag, visible in `ps`, not an environment
/// variable.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct LaunchArgs {
    /// The launch this process belongs to: part of every service name, so a process
    /// started for the same run by anyone else (another launch, by hand) never joins it.
    #[arg(long, value_name = "ID", default_value = "")]
    pub launch: String,
}

/// An error caused by what the user gave us (as opposed to a failure of the program).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// The command was stopped by SIGINT / SIGTERM after saving what it had (exit code 130,
/// as a shell reports Ctrl-C).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Interrupted(pub String);

/// Prints `result`'s error and maps it to the exit code: 2 for bad input (config or
/// arguments), 130 for an interruption, 1 for anything else. A stderr that cannot be
/// written (a log on a full disk) loses the message, never the exit code.
pub fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    use std::io::Write;
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<Interrupted>() => {
            let _ = writeln!(std::io::stderr(), "{e:#}");
            ExitCode::from(130)
        }
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "error: {e:#}");
            let bad_input = e
                .chain()
                .any(|c| c.is::<ConfigError>() || c.is::<BadInput>());
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
