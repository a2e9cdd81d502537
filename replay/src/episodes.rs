//! Whole episodes only: an actor publishes an episode in slices, and its transitions enter
//! the buffer once the last step is there. An actor killed between two slices thus never
//! leaves half an episode in replay: the part already received is counted and dropped
//! when that actor's next episode (or next process) starts.

use crate::ReplayBuffer;
use common::cut::{Cut, MAX_ACTORS};
use common::Transition;

/// What one call of [`Assembler::accept`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Accepted {
    /// Transitions of completed episodes moved into the buffer.
    pub inserted: usize,
    /// Transitions of episodes that can no longer complete (dropped).
    pub discarded: usize,
}

/// Per actor, the steps of its episode in progress.
#[derive(Debug, Default)]
pub struct Assembler {
    staged: Vec<Vec<Transition>>,
    /// The episodes inserted so far (what a sample request waits for).
    pub inserted: Cut,
}

impl Assembler {
    /// An assembler whose buffer already holds the episodes of `inserted` (a resumed run).
    pub fn new(inserted: Cut) -> Self {
        Self {
            staged: vec![Vec::new(); MAX_ACTORS],
            inserted,
        }
    }

    /// Takes one published slice; completed episodes go into `buffer`.
    pub fn accept(
        &mut self,
        slice: &[Transition],
        buffer: &mut ReplayBuffer<Transition>,
    ) -> Accepted {
        let mut r = Accepted::default();
        for t in slice {
            let Some(staged) = self.staged.get_mut(t.actor as usize) else {
                r.discarded += 1;
                continue;
            };
            // The next step of the staged episode, or a relabelled copy after its steps.
            let continues = staged.last().is_some_and(|last| {
                last.episode_id() == t.episode_id() && (t.relabelled || last.step + 1 == t.step)
            });
            if !continues {
                r.discarded += staged.len();
                staged.clear();
            }
            if staged.is_empty() && t.step != 0 {
                // The tail of an episode whose beginning was dropped.
                r.discarded += 1;
                continue;
            }
            staged.push(*t);
            if t.last {
                r.inserted += staged.len();
                for s in staged.drain(..) {
                    buffer.push(s);
                }
                self.inserted.add(t.episode_id());
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::transition::EpisodeId;

    fn episode(id: EpisodeId, len: u32) -> Vec<Transition> {
        (0..len)
            .map(|step| Transition {
                actor: id.actor,
                generation: id.generation,
                episode: id.episode,
                step,
                truncated: step + 1 == len,
                last: step + 1 == len,
                ..Default::default()
            })
            .collect()
    }

    #[test]
    fn only_whole_episodes_enter_the_buffer() {
        let mut buffer = ReplayBuffer::new(1000);
        let mut a = Assembler::new(Cut::default());
        let id = |actor, generation, episode| EpisodeId {
            actor,
            generation,
            episode,
        };
        // Actor 0's episode arrives in two slices, interleaved with actor 1's.
        let e0 = episode(id(0, 0, 0), 100);
        assert_eq!(a.accept(&e0[..64], &mut buffer), Accepted::default());
        let e1 = episode(id(1, 0, 0), 30);
        assert_eq!(a.accept(&e1, &mut buffer).inserted, 30);
        assert_eq!(a.accept(&e0[64..], &mut buffer).inserted, 100);
        assert_eq!(buffer.len(), 130);
        assert!(a.inserted.covers(id(0, 0, 0)) && !a.inserted.covers(id(0, 0, 1)));
        // Actor 0 dies after the first slice of episode 1; generation 1 starts over.
        let half = episode(id(0, 0, 1), 100);
        a.accept(&half[..64], &mut buffer);
        let next = episode(id(0, 1, 0), 10);
        let r = a.accept(&next, &mut buffer);
        assert_eq!((r.inserted, r.discarded), (10, 64));
        // A tail without its beginning is dropped, never inserted.
        let r = a.accept(&half[64..], &mut buffer);
        assert_eq!((r.inserted, r.discarded), (0, 36));
        assert_eq!(buffer.len(), 140);
        assert!(buffer.iter().all(|t| t.episode_id() != id(0, 0, 1)));
        assert!(a.inserted.covers(id(0, 0, 5)) && a.inserted.covers(id(0, 1, 0)));
        // n-step windows that reach the end carry its terminal flag before the last step:
        // the episode still goes in whole, at its last step.
        let mut nstep = episode(id(1, 0, 1), 5);
        for t in &mut nstep[2..] {
            t.terminal = true;
        }
        assert_eq!(a.accept(&nstep[..4], &mut buffer).inserted, 0);
        assert_eq!(a.accept(&nstep[4..], &mut buffer).inserted, 5);
    }
}
