//! The bridge: a run's iceoryx2 services joined across hosts through Zenoh.
//!
//! iceoryx2 is one host's shared memory. With actors on other hosts, each host runs one
//! bridge process beside its own iceoryx2 services; actors, replay and learner are
//! unchanged and talk to their local services as on one host.
//!
//! ```text
//!  actors' host                                   learner's host
//!  actor k ─transitions, episodes─▶ bridge ══Zenoh══▶ bridge ─▶ replay, learner
//!  actor k ◀─weights, control────── (actors) ◀═══════ (learner) ◀─ learner
//! ```
//!
//! Zenoh keys are `ebe/<run id>/<service>` (`transitions`, `episodes`, `weights`,
//! `control`) plus `ebe/<run id>/heartbeat/<side>`. Reliable transport with blocking
//! congestion control, so a slow consumer blocks the publisher instead of dropping; every
//! frame carries a sequence number per source, so a lost frame is detected (the receiving
//! bridge then stops, naming it, and forwards nothing after the gap), and an episode end is
//! forwarded only after the transitions frames its host sent before it. A bridge that has
//! heard nothing from its peer for `--silence` seconds stops with exit 1, naming it.

pub mod actors_side;
pub mod bench;
pub mod frame;
pub mod learner_side;
pub mod link;

pub use link::{Options, Side};
