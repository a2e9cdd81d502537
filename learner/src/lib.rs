//! The learner around the learning core (the `learning` crate: networks, losses, updates).
//! The runtime: `trainer` (the gradient steps of each episode end, metrics, evaluation
//! with `evaluation`, checkpoints with `checkpoint` (compacted with `compact`), the run directory with `run_dir`,
//! TensorBoard with `tensorboard`), fed by `train_local` in one process or by the
//! distributed learner `runtime` over IPC; it never touches loss math. The tools: `sweep`
//! and `results`, `plot`, `progress`, `bench`, `torch_check`, `cli`.

pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod compact;
pub mod demos;
pub mod dims;
pub mod evaluation;
pub mod metrics;
mod pending;
pub mod plot;
pub mod progress;
pub mod results;
pub mod run_dir;
pub mod runtime;
pub mod sweep;
pub mod tensorboard;
pub mod torch_check;
pub mod train_local;
pub mod trainer;
