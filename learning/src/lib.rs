//! The learning core: the networks and losses of SAC / DIAYN / EBE-AC in tch (libtorch),
//! one file per method in `methods/`, sharing the networks (`nets`), Adam and temperatures
//! (`optim`) and one SAC agent's update (`agent`) on the fast hand-written passes
//! (`manual`), with every loss also written as its equation on autograd (`reference`,
//! `algo.backend = "reference"`). A batch in (`batch`), updated weights out: the runtime
//! that feeds it (the `learner` crate) never touches loss math, and nothing here touches
//! IPC, files or the command line.

pub mod agent;
pub mod batch;
pub mod elementwise;
pub mod kernels;
pub mod manual;
pub mod methods;
pub mod nets;
pub mod optim;
pub mod reference;
