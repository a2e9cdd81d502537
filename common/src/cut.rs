//! Sets of episodes closed under "earlier", per actor and process generation: what the
//! learner has accounted, what replay has inserted, what a checkpoint holds. Shared by the
//! distributed runtime and `train-local`, which has no IPC.

use crate::transition::EpisodeId;
use iceoryx2::prelude::ZeroCopySend;

/// Most actors a run may have (sizes a [`Cut`] and the IPC services).
pub const MAX_ACTORS: usize = 32;

/// A set of episodes closed under "earlier": per actor, a process generation and how many
/// episodes of that generation (every episode of an older generation is in). The
/// learner's accounted episodes, what replay has inserted, and what a snapshot keeps.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
pub struct Cut {
    pub generations: [u32; MAX_ACTORS],
    pub episodes: [u32; MAX_ACTORS],
}

impl Default for Cut {
    fn default() -> Self {
        Self {
            generations: [0; MAX_ACTORS],
            episodes: [0; MAX_ACTORS],
        }
    }
}

impl Cut {
    /// Whether episode `id` is in the set.
    pub fn covers(&self, id: EpisodeId) -> bool {
        let a = id.actor as usize;
        a < MAX_ACTORS
            && (u32::from(id.generation), id.episode) < (self.generations[a], self.episodes[a])
    }

    /// Adds episode `id` (and, per the closure, everything before it); returns whether it
    /// is the first of a newer generation of its actor.
    pub fn add(&mut self, id: EpisodeId) -> bool {
        let a = id.actor as usize;
        if a >= MAX_ACTORS {
            return false;
        }
        let g = u32::from(id.generation);
        let newer = g > self.generations[a];
        if newer || (g == self.generations[a] && id.episode >= self.episodes[a]) {
            self.generations[a] = g;
            self.episodes[a] = id.episode + 1;
        }
        newer
    }

    /// Whether every episode of `other` is in this set.
    pub fn contains(&self, other: &Cut) -> bool {
        (0..MAX_ACTORS).all(|a| {
            other.episodes[a] == 0
                || (self.generations[a], self.episodes[a])
                    >= (other.generations[a], other.episodes[a])
        })
    }

    /// Where actor `actor`'s process of `generation` starts: the episodes of its own
    /// generation already in the set (a resumed run), else 0.
    pub fn next_episode(&self, actor: u32, generation: u8) -> u32 {
        let a = actor as usize;
        if a < MAX_ACTORS && self.generations[a] == u32::from(generation) {
            self.episodes[a]
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(actor: u32, generation: u8, episode: u32) -> EpisodeId {
        EpisodeId {
            actor,
            generation,
            episode,
        }
    }

    #[test]
    fn a_cut_holds_each_actors_first_episodes_and_older_generations() {
        let mut cut = Cut::default();
        assert!(!cut.covers(id(0, 0, 0)));
        assert!(!cut.add(id(0, 0, 0)));
        assert!(!cut.add(id(0, 0, 1)));
        assert!(cut.covers(id(0, 0, 1)) && !cut.covers(id(0, 0, 2)));
        assert!(!cut.covers(id(1, 0, 0)), "other actors are apart");
        // A restart: generation 1 counts from 0, everything of generation 0 is in.
        assert!(cut.add(id(0, 1, 0)));
        assert!(cut.covers(id(0, 0, 99)) && cut.covers(id(0, 1, 0)));
        assert!(
            !cut.add(id(0, 0, 7)),
            "a late episode of the old generation"
        );
        assert_eq!((cut.generations[0], cut.episodes[0]), (1, 1));
        // Containment is what replay waits for.
        let mut replay = Cut::default();
        assert!(replay.contains(&Cut::default()) && !replay.contains(&cut));
        replay.add(id(0, 1, 3));
        assert!(replay.contains(&cut) && !cut.contains(&replay));
        // Where a (resumed) actor process goes on.
        assert_eq!(cut.next_episode(0, 1), 1);
        assert_eq!(cut.next_episode(0, 2), 0, "a restart starts at 0");
        assert_eq!(cut.next_episode(5, 0), 0);
    }
}
