//! The actor side of the system: the environments (rapier3d UR3 tasks and Pendulum), the
//! scripted expert that proves the UR3 tasks solvable, pictures of the scene, and the
//! env benchmark, and how an actor acts (`acting`). Step 3 adds the acting process.

pub mod acting;
pub mod bench;
pub mod cli;
pub mod env;
pub mod expert;
pub mod render;
