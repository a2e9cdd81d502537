//! The transition record: one env step as the actor publishes it and the replay buffer
//! stores it. Fixed-size and `#[repr(C)]`, so that it can later travel through shared
//! memory unchanged; sized for the largest task (Pick-and-Drag).

use iceoryx2::prelude::ZeroCopySend;

/// Largest state, heuristic and action sizes over the tasks (Pick-and-Drag: 68 and the
/// optional time feature, 7, 7).
pub const MAX_STATE: usize = 69;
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
    /// The scripted expert (the first steps of an expert-start episode) or the uniform
    /// random warm-up: not a policy of the learner.
    pub const EXPERT: Acting = Acting(2);
    pub const RANDOM: Acting = Acting(3);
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
    /// Env steps the reward sums (`algo.n_step`): the value of `next_state` is discounted
    /// by gamma^horizon. 1 for a plain transition.
    pub horizon: u16,
    /// The last transition its actor publishes for the episode (its end flags may also be
    /// set on earlier n-step windows, and relabelled copies follow the last step).
    pub last: bool,
    /// A copy of step `step` with the target relabelled (HER, `replay.her_copies`), not a
    /// step of the episode.
    pub relabelled: bool,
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
            horizon: 1,
            last: false,
            relabelled: false,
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
}

/// Turns one episode's plain transitions into `n`-step ones (in place): each reward becomes
/// the discounted sum of the next up to `n` rewards, `next_state` (and `next_z`) the state
/// after the last of them, with its end flags, and `horizon` their number. Truncation-correct:
/// a window that reaches the time-out bootstraps from the last state, one that reaches a
/// terminal step does not. `n = 1` changes nothing.
pub fn n_step(episode: &mut [Transition], n: u32, gamma: f64) {
    let n = n.max(1) as usize;
    if n == 1 {
        return;
    }
    let plain = episode.to_vec();
    for (i, t) in episode.iter_mut().enumerate() {
        let end = (i + n).min(plain.len());
        let (mut sum, mut discount) = (0.0f64, 1.0f64);
        for p in &plain[i..end] {
            sum += discount * p.reward as f64;
            discount *= gamma;
        }
        let last = &plain[end - 1];
        t.reward = sum as f32;
        t.next_state = last.next_state;
        t.next_z = last.next_z;
        t.terminal = last.terminal;
        t.truncated = last.truncated;
        t.horizon = (end - i) as u16;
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
        // 171 f32 + 4 one-byte fields + 3 u32 + u16 + 2 one-byte fields: no hidden padding.
        assert_eq!(std::mem::size_of::<Transition>(), 171 * 4 + 4 + 3 * 4 + 4);
        let mut t = Transition::default();
        fill(&mut t.state, &[1.0, 2.0]);
        assert_eq!(&t.state[..3], &[1.0, 2.0, 0.0]);
    }

    #[test]
    fn n_step_windows_stop_at_the_episode_end() {
        // Four steps, rewards 1, 2, 3, 4; the last is terminal (or a time-out).
        let episode = |last_terminal: bool| -> Vec<Transition> {
            (0..4)
                .map(|i| {
                    let mut t = Transition {
                        reward: (i + 1) as f32,
                        step: i,
                        terminal: i == 3 && last_terminal,
                        truncated: i == 3 && !last_terminal,
                        last: i == 3,
                        ..Transition::default()
                    };
                    t.next_state[0] = (i + 1) as f32;
                    t
                })
                .collect()
        };
        let mut e = episode(true);
        n_step(&mut e, 3, 0.5);
        assert_eq!(e[0].reward, 1.0 + 0.5 * 2.0 + 0.25 * 3.0);
        assert_eq!(
            (e[0].next_state[0], e[0].horizon, e[0].terminal),
            (3.0, 3, false)
        );
        assert_eq!(e[2].reward, 3.0 + 0.5 * 4.0);
        assert_eq!(
            (e[2].next_state[0], e[2].horizon, e[2].terminal),
            (4.0, 2, true)
        );
        assert!(
            !e[2].last && e[3].last,
            "the episode's last step stays marked"
        );
        assert_eq!((e[3].reward, e[3].horizon, e[3].terminal), (4.0, 1, true));
        let mut t = episode(false);
        n_step(&mut t, 3, 0.5);
        assert!(t[1].truncated && !t[1].terminal, "a time-out bootstraps");
        let mut one = episode(true);
        n_step(&mut one, 1, 0.5);
        assert_eq!(one, episode(true), "n = 1 changes nothing");
    }
}
