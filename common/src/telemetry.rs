//! Logging: `tracing` to stderr, filtered by `RUST_LOG` (default `info`, Zenoh's own
//! messages only from errors: the bridge names what fails itself).

use std::io::IsTerminal;
use tracing_subscriber::EnvFilter;

/// Installs the stderr subscriber once; later calls are no-ops. Colours only on a
/// terminal (a log file gets plain text).
pub fn init() {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,zenoh=error"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}
