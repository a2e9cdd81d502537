//! Every random stream of a run, derived from the one master seed in one place, so that
//! train-local and the distributed runtime draw the same numbers for the same purpose.

use crate::Rng;

const ACTING: u64 = 1 << 32;
const EPISODE: u64 = 2 << 32;
const REPLAY: u64 = 3 << 32;
const LEARNER: u64 = 4 << 32;
const EVAL: u64 = 5 << 32;
const CURRICULUM: u64 = 6 << 32;
const DEMO: u64 = 7 << 32;
const HER: u64 = 8 << 32;

/// The seed of episode `episode` of actor `actor`: its env reset and, through
/// [`acting_stream`], its action noise, policy selection and DIAYN skill. An actor's
/// state between episodes is thus just its episode index (what a resumed run restores).
pub fn episode_seed(master: u64, actor: u32, episode: u64) -> u64 {
    Rng::derive(master ^ (EPISODE + actor as u64), episode).next_u64()
}

/// The acting stream of the episode reset from `episode_seed`.
pub fn acting_stream(episode_seed: u64) -> Rng {
    Rng::derive(episode_seed, ACTING)
}

/// The curriculum stream of the episode reset from `episode_seed` (whether and how long
/// the expert starts it), apart from the acting stream so that turning the curriculum on
/// or off leaves the acting draws as they were.
pub fn curriculum_stream(episode_seed: u64) -> Rng {
    Rng::derive(episode_seed, CURRICULUM)
}

/// The reset seed of expert demonstration `index`, and the stream that samples the
/// demonstrations into batches.
pub fn demo_seed(master: u64, index: u64) -> u64 {
    Rng::derive(master ^ DEMO, index).next_u64()
}

pub fn demo_stream(master: u64) -> Rng {
    Rng::derive(master, DEMO)
}

/// The stream that draws the relabelled targets of the episode reset from
/// `episode_seed`.
pub fn her_stream(episode_seed: u64) -> Rng {
    Rng::derive(episode_seed, HER)
}

/// A restarted actor's identity in the seed streams: generation 0 is the original
/// process, each restart gets fresh episode seeds.
pub fn restarted(actor: u32, generation: u32) -> u32 {
    actor + generation * crate::cut::MAX_ACTORS as u32
}

/// The replay buffer's sampling stream.
pub fn replay_stream(master: u64) -> Rng {
    Rng::derive(master, REPLAY)
}

/// The learner's seed (network initialization and libtorch's generator).
pub fn learner_seed(master: u64) -> u64 {
    Rng::derive(master, LEARNER).next_u64()
}

/// The env reset seed of evaluation episode `index` (the same set at every evaluation).
pub fn eval_seed(master: u64, index: u64) -> u64 {
    Rng::derive(master ^ EVAL, index).next_u64()
}
