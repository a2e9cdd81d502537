//! The lab around the processes of a run: [`launch`] starts and supervises a run's
//! processes on one host (`deploy/local.sh`), [`two_hosts`] two such launches joined by
//! bridges, [`sweep`] trains configs x seeds as `learner train-local` jobs and tabulates
//! them with [`results`], [`plot`] draws the charts ([`mechanism`] EBE-AC's own), [`progress`] is the live progress bar;
//! [`cli`] is the `lab` binary. Nothing here touches loss math or IPC payloads.

pub mod cli;
pub mod launch;
pub mod mechanism;
pub mod plot;
pub mod progress;
pub mod results;
pub mod sweep;
pub mod two_hosts;
