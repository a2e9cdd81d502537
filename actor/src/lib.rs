//! The actor side of the system: the environments (rapier3d UR3 tasks and Pendulum), the
//! scripted expert that proves the UR3 tasks solvable, pictures of the scene, and the
//! env benchmark, how an actor acts (`acting`), the actor process (`process`), and a
//! trained policy read from a checkpoint (`trained`).

pub mod acting;
pub mod bench;
pub mod cli;
pub mod env;
pub mod episode_data;
pub mod expert;
pub mod export;
pub mod process;
pub mod render;
pub mod trained;
