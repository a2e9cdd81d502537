//! The actor side of the system: the environments (rapier3d UR3 tasks and Pendulum), the
//! scripted expert that proves the UR3 tasks solvable, and pictures of the scene.

pub mod env;
pub mod expert;
