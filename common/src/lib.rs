//! Shared by every process of the system: the run configuration, the seeded RNG, the
//! command-line plumbing (config flags, exit codes) and logging.
//!
//! It also holds the transition record and the pure-Rust policy forward pass, so that
//! actors never link libtorch.

pub mod checkpoints;
pub mod cli;
pub mod config;
pub mod counters;
pub mod cut;
pub mod files;
pub mod ipc;
pub mod method;
pub mod policy;
pub mod rng;
pub mod run_lock;
pub mod seeds;
pub mod signals;
pub mod telemetry;
pub mod transition;

pub use config::{Config, ConfigError, Task};
pub use rng::Rng;
pub use transition::Transition;
