//! The transition record: one env step as the actor publishes it and the replay buffer
//! stores it. Fixed-size and `#[repr(C)]`, so that it can later travel through shared
//! memory unchanged; sized for the largest task (Pick-and-Drag).

use iceoryx2::prelude::ZeroCopySend;

/// Largest state, heuristic and action sizes over the tasks (Pick-and-Drag: 68, 7, 7).
pub const MAX_STATE: usize = 68;
pub const MAX_Z: usize = 7;
pub const MAX_ACTION: usize = 7;
/// DIAYN's continuous skill dimension L (appendix B.1.3 and Table 1).
pub const SKILL_DIM: usize = 5;
/// Most reward terms of a task (Pick-and-Drag reports six).
pub const MAX_TERMS: usize = 6;

/// Which policy produced the action (EBE-AC acts with pi_s or pi_z).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
pub struct Acting(pub u8);

impl Acting {
    /// The policy without heuristic information (SAC, DIAYN, EBE-AC's pi_s).
    pub const PLAIN: Acting = Acting(0);
    /// EBE-AC's pi_z, which sees the heuristic z.
    pub const HEURISTIC: Acting = Acting(1);
}

/// One env step: s, a, r (and each reward term), s', the end flags, z and z', the DIAYN
/// skill, and who acted. Unused tail entries of the arrays are zero.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
pub struct Transition {
    pub state: [f32; MAX_STATE],
    pub next_state: [f32; MAX_STATE],
    pub action: [f32; MAX_ACTION],
    pub z: [f32; MAX_Z],
    pub next_z: [f32; MAX_Z],
    pub skill: [f32; SKILL_DIM],
    pub terms: [f32; MAX_TERMS],
    pub reward: f32,
    /// Success or failure: no bootstrapping from s'.
    pub terminal: bool,
    /// The time limit: bootstrapping from s' continues.
    pub truncated: bool,
    pub acting: Acting,
    /// The actor process's generation (restarts), with `actor` and `episode` naming the
    /// episode this step belongs to.
    pub generation: u8,
    pub actor: u32,
    /// Episode index within the actor, and step within the episode (0-based).
    pub episode: u32,
    pub step: u32,
}

impl Default for Transition {
    fn default() -> Self {
        Self {
            state: [0.0; MAX_STATE],
            next_state: [0.0; MAX_STATE],
            action: [0.0; MAX_ACTION],
            z: [0.0; MAX_Z],
            next_z: [0.0; MAX_Z],
            skill: [0.0; SKILL_DIM],
            terms: [0.0; MAX_TERMS],
            reward: 0.0,
            terminal: false,
            truncated: false,
            acting: Acting::PLAIN,
            generation: 0,
            actor: 0,
            episode: 0,
            step: 0,
        }
    }
}

/// Which episode a transition belongs to: actor, process generation, episode index.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EpisodeId {
    pub actor: u32,
    pub generation: u8,
    pub episode: u32,
}

impl Transition {
    pub fn episode_id(&self) -> EpisodeId {
        EpisodeId {
            actor: self.actor,
            generation: self.generation,
            episode: self.episode,
        }
    }

    /// The last step of its episode (success, failure or time-out).
    pub fn ends_episode(&self) -> bool {
        self.terminal || self.truncated
    }
}

/// Copies `src` into the front of `dst` (the rest stays zero). Panics if `src` is longer:
/// sizes are checked once against the env spec, not per copy.
pub fn fill<const N: usize>(dst: &mut [f32; N], src: &[f32]) {
    dst[..src.len()].copy_from_slice(src);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_fixed_and_padded_once() {
        // 169 f32 + 4 one-byte fields + 3 u32: no hidden padding.
        assert_eq!(std::mem::size_of::<Transition>(), 169 * 4 + 4 + 3 * 4);
        let mut t = Transition::default();
        fill(&mut t.state, &[1.0, 2.0]);
        assert_eq!(&t.state[..3], &[1.0, 2.0, 0.0]);
    }
}
