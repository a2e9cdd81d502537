//! The learner: networks and losses of SAC / DIAYN / EBE-AC in tch (libtorch), one file
//! per method in `methods/`, sharing the networks (`nets`), Adam and temperatures
//! (`optim`) and one SAC agent's update (`agent`). The algorithm code never touches IPC;
//! the runtime (`trainer` with its `run_dir` and `evaluation`, fed by `train_local` in one
//! process or by the distributed learner `runtime`) never touches loss math.

pub mod agent;
pub mod batch;
pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod demos;
pub mod evaluation;
pub mod manual;
pub mod methods;
pub mod metrics;
pub mod nets;
pub mod optim;
pub mod plot;
pub mod progress;
pub mod reference;
pub mod results;
pub mod run_dir;
pub mod runtime;
pub mod sweep;
pub mod tensorboard;
pub mod torch_check;
pub mod train_local;
pub mod trainer;
