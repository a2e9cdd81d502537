//! Which of the two UR3 tasks an env runs, apart from the env itself, so that the
//! Cartesian action mapping and the arm share it without reaching into each other.

use common::Task;

/// The two UR3 tasks. Every UR3 function matches on both, so no other task can fall into
/// one of their arms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ur3Task {
    PickAndLift,
    PickAndDrag,
}

impl Ur3Task {
    /// The UR3 task `task` is, if it is one.
    pub fn of(task: Task) -> Option<Self> {
        match task {
            Task::PickAndLift => Some(Self::PickAndLift),
            Task::PickAndDrag => Some(Self::PickAndDrag),
            Task::Pendulum => None,
        }
    }

    pub fn task(self) -> Task {
        match self {
            Self::PickAndLift => Task::PickAndLift,
            Self::PickAndDrag => Task::PickAndDrag,
        }
    }
}
