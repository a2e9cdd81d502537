//! The learner: networks and losses of SAC / DIAYN / EBE-AC in tch (libtorch), one file
//! per method in `methods/`, sharing the networks (`nets`), Adam and temperatures
//! (`optim`) and one SAC agent's update (`sac`). The algorithm code never touches IPC;
//! the runtime (`train_local`, later the distributed learner) never touches loss math.

pub mod agent;
pub mod batch;
pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod demos;
pub mod manual;
pub mod methods;
pub mod metrics;
pub mod nets;
pub mod optim;
pub mod plot;
pub mod progress;
pub mod results;
pub mod runtime;
pub mod sweep;
pub mod torch_check;
pub mod train_local;
