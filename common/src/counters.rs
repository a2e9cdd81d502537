//! A process's counters in `<run dir>/counters/<name>.json`, rewritten every
//! [`EVERY`] while it runs, so that a killed process leaves its last ones.

use crate::Config;
use std::time::{Duration, Instant};

/// How often a running process rewrites its counters.
pub const EVERY: Duration = Duration::from_secs(2);

/// The periodic writer of one process's counters.
pub struct Periodic {
    name: String,
    written: Instant,
}

impl Periodic {
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            written: Instant::now(),
        }
    }

    /// `counters()` written if [`EVERY`] has passed since the last write; a failure is
    /// logged, not fatal (the final write at the end is the one that must succeed).
    pub fn tick<T: serde::Serialize>(&mut self, cfg: &Config, counters: impl FnOnce() -> T) {
        if self.written.elapsed() < EVERY {
            return;
        }
        self.written = Instant::now();
        let written = serde_json::to_string(&counters())
            .map_err(std::io::Error::other)
            .and_then(|json| cfg.write_counters(&self.name, &json));
        if let Err(e) = written {
            tracing::warn!("{}: writing its counters: {e}", self.name);
        }
    }
}
