//! Replay: the fixed-capacity FIFO buffer with uniform sampling that every method trains
//! from, and the replay process that puts it behind the iceoryx2 `transitions` and
//! `sample` services.

pub mod bench;
pub mod bench_ipc;
pub mod buffer;
pub mod episodes;
pub mod service;
pub mod snapshot;

pub use buffer::ReplayBuffer;
