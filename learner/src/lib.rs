//! The learner: networks and losses of SAC / DIAYN / EBE-AC in tch (libtorch), the
//! 50-step update loop and the weight broadcast (Steps 2 and 3).
//!
//! For now it holds the libtorch check that `learner info` runs: it proves that the
//! bootstrapped libtorch links, loads through the rpath and computes correctly.

pub mod cli;
pub mod torch_check;
