//! The learner around the learning core (the `learning` crate: networks, losses, updates):
//! `trainer` (the gradient steps of each episode end, metrics, evaluation with
//! `evaluation`, checkpoints with `checkpoint` (compacted with `compact`), the run directory
//! with `run_dir`, TensorBoard with `tensorboard`), fed by `train_local` in one process or
//! by the distributed learner `runtime` over IPC; it never touches loss math. `bench` and
//! `torch_check` time and check libtorch; `cli` is the `learner` binary. The lab (launch,
//! sweeps, plots, results) is the `lab` crate.

pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod compact;
pub mod demos;
pub mod dims;
pub mod evaluation;
pub mod metrics;
mod pending;
pub mod run_dir;
pub mod runtime;
pub mod tensorboard;
pub mod torch_check;
pub mod train_local;
pub mod trainer;
