//! The replay part of a full checkpoint: the buffer's transitions (oldest first), the
//! sampling stream and the episodes they belong to, in one binary file
//! (`checkpoints/<episodes>/replay.bin`). Transitions are written field by field in
//! little-endian order, so the file does not depend on the in-memory layout.

use crate::ReplayBuffer;
use anyhow::Context;
use common::cut::{Cut, MAX_ACTORS};
use common::transition::{Acting, MAX_ACTION, MAX_STATE, MAX_TERMS, MAX_Z, SKILL_DIM};
use common::{Rng, Transition};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

const MAGIC: &[u8; 8] = b"EBEREPL2";
/// Bytes per transition in the file.
pub const RECORD: usize =
    4 * (2 * MAX_STATE + MAX_ACTION + 2 * MAX_Z + SKILL_DIM + MAX_TERMS + 1) + 4 + 3 * 4 + 4;

/// Bytes before the first transition: magic, count, the stream's state, the cut.
const HEADER: usize = 8 + 8 + 6 * 8 + 2 * MAX_ACTORS * 4;

/// A replay buffer as a checkpoint holds it.
#[derive(Debug)]
pub struct Snapshot {
    pub transitions: Vec<Transition>,
    pub rng: Rng,
    /// The episodes the transitions belong to.
    pub cut: Cut,
}

impl Snapshot {
    /// The buffer of `capacity` this snapshot fills (the newest transitions if it holds
    /// more than fit).
    pub fn into_buffer(self, capacity: usize) -> (ReplayBuffer<Transition>, Rng, Cut) {
        let mut buffer = ReplayBuffer::new(capacity);
        for t in self.transitions {
            buffer.push(t);
        }
        (buffer, self.rng, self.cut)
    }
}

fn put_f32s(out: &mut Vec<u8>, xs: &[f32]) {
    for x in xs {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// Appends `t` as the file stores it ([`RECORD`] bytes).
pub fn encode(t: &Transition, out: &mut Vec<u8>) {
    put_f32s(out, &t.state);
    put_f32s(out, &t.next_state);
    put_f32s(out, &t.action);
    put_f32s(out, &t.z);
    put_f32s(out, &t.next_z);
    put_f32s(out, &t.skill);
    put_f32s(out, &t.terms);
    put_f32s(out, &[t.reward]);
    out.extend_from_slice(&[
        t.terminal as u8,
        t.truncated as u8,
        t.acting.0,
        t.generation,
    ]);
    for x in [t.actor, t.episode, t.step] {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out.extend_from_slice(&t.horizon.to_le_bytes());
    out.extend_from_slice(&[t.last as u8, t.relabelled as u8]);
}

fn take_f32s<const N: usize>(bytes: &mut &[u8]) -> [f32; N] {
    let mut out = [0.0; N];
    for (x, chunk) in out.iter_mut().zip(bytes.chunks_exact(4)) {
        *x = f32::from_le_bytes(chunk.try_into().expect("4 bytes"));
    }
    *bytes = &bytes[4 * N..];
    out
}

fn take_u32(bytes: &mut &[u8]) -> u32 {
    let x = u32::from_le_bytes(bytes[..4].try_into().expect("4 bytes"));
    *bytes = &bytes[4..];
    x
}

/// The transition of one [`RECORD`]; `None` if its flags are corrupt.
pub fn decode(mut b: &[u8]) -> Option<Transition> {
    let state = take_f32s(&mut b);
    let next_state = take_f32s(&mut b);
    let action = take_f32s(&mut b);
    let z = take_f32s(&mut b);
    let next_z = take_f32s(&mut b);
    let skill = take_f32s(&mut b);
    let terms = take_f32s(&mut b);
    let [reward] = take_f32s(&mut b);
    let flag = |x: u8| (x <= 1).then_some(x == 1);
    let (terminal, truncated) = (flag(b[0])?, flag(b[1])?);
    let (acting, generation) = (Acting(b[2]), b[3]);
    b = &b[4..];
    let (actor, episode, step) = (take_u32(&mut b), take_u32(&mut b), take_u32(&mut b));
    let horizon = u16::from_le_bytes([b[0], b[1]]);
    let (last, relabelled) = (flag(b[2])?, flag(b[3])?);
    Some(Transition {
        state,
        next_state,
        action,
        z,
        next_z,
        skill,
        terms,
        reward,
        terminal,
        truncated,
        acting,
        generation,
        actor,
        episode,
        step,
        horizon,
        last,
        relabelled,
    })
}

/// Writes the transitions of `buffer` that belong to `cut`'s episodes, the sampling stream
/// `rng` and `cut` to `path` (through a temporary file, so `path` is whole or absent).
/// Returns how many transitions were written.
pub fn write(
    path: &Path,
    buffer: &ReplayBuffer<Transition>,
    rng: &Rng,
    cut: &Cut,
) -> anyhow::Result<u64> {
    let tmp = path.with_extension("tmp");
    let written = write_to(&tmp, path, buffer, rng, cut);
    if written.is_err() {
        // A full disk, say: leave nothing half-written behind.
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// [`write`] into `tmp`, then renamed to `path`.
fn write_to(
    tmp: &Path,
    path: &Path,
    buffer: &ReplayBuffer<Transition>,
    rng: &Rng,
    cut: &Cut,
) -> anyhow::Result<u64> {
    let file = std::fs::File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut w = BufWriter::new(file);
    let kept: Vec<&Transition> = buffer
        .iter()
        .filter(|t| cut.covers(t.episode_id()))
        .collect();
    let mut head = Vec::with_capacity(HEADER);
    head.extend_from_slice(MAGIC);
    head.extend_from_slice(&(kept.len() as u64).to_le_bytes());
    for word in rng.state() {
        head.extend_from_slice(&word.to_le_bytes());
    }
    for x in cut.generations.iter().chain(&cut.episodes) {
        head.extend_from_slice(&x.to_le_bytes());
    }
    w.write_all(&head)?;
    let mut record = Vec::with_capacity(RECORD);
    for t in &kept {
        record.clear();
        encode(t, &mut record);
        debug_assert_eq!(record.len(), RECORD);
        w.write_all(&record)?;
    }
    let file = w.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    std::fs::rename(tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(kept.len() as u64)
}

/// Checks that `path` is a whole snapshot (its header, and a length that fits the
/// transitions it announces) without reading them; returns their number.
pub fn check(path: &Path) -> anyhow::Result<u64> {
    let mut file =
        std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut head = [0u8; 16];
    let bad = |what: &str| anyhow::anyhow!("{}: not a replay snapshot ({what})", path.display());
    file.read_exact(&mut head).map_err(|_| bad("too short"))?;
    if &head[..8] != MAGIC {
        return Err(bad("wrong magic"));
    }
    let count = u64::from_le_bytes(head[8..].try_into().expect("8 bytes"));
    let want = (HEADER + count as usize * RECORD) as u64;
    let len = file.metadata()?.len();
    if len != want {
        return Err(bad(&format!(
            "{count} transitions announced in {want} bytes, file has {len}"
        )));
    }
    Ok(count)
}

/// Reads a snapshot [`write`] wrote; fails naming the file if it is not one or is cut short.
pub fn read(path: &Path) -> anyhow::Result<Snapshot> {
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut r = BufReader::new(file);
    let bad = |what: &str| anyhow::anyhow!("{}: not a replay snapshot ({what})", path.display());
    let mut magic = [0u8; 8];
    r.read_exact(&mut magic).map_err(|_| bad("too short"))?;
    if &magic != MAGIC {
        return Err(bad("wrong magic"));
    }
    let mut word = [0u8; 8];
    let mut next_u64 = |r: &mut BufReader<std::fs::File>| -> anyhow::Result<u64> {
        r.read_exact(&mut word)
            .map_err(|_| bad("header cut short"))?;
        Ok(u64::from_le_bytes(word))
    };
    let count = next_u64(&mut r)?;
    let mut rng = [0u64; 6];
    for w in &mut rng {
        *w = next_u64(&mut r)?;
    }
    let mut cut = Cut::default();
    let mut x = [0u8; 4];
    for v in cut.generations.iter_mut().chain(cut.episodes.iter_mut()) {
        r.read_exact(&mut x).map_err(|_| bad("header cut short"))?;
        *v = u32::from_le_bytes(x);
    }
    let mut transitions = Vec::with_capacity(count.min(1 << 24) as usize);
    let mut record = vec![0u8; RECORD];
    for i in 0..count {
        r.read_exact(&mut record)
            .map_err(|_| bad(&format!("{count} transitions announced, file ends at {i}")))?;
        transitions
            .push(decode(&record).ok_or_else(|| bad(&format!("transition {i} is corrupt")))?);
    }
    Ok(Snapshot {
        transitions,
        rng: Rng::from_state(rng),
        cut,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::transition::EpisodeId;

    #[test]
    fn round_trip_keeps_the_cut_only() {
        let mut buffer = ReplayBuffer::new(8);
        for i in 0..10u32 {
            let mut t = Transition {
                actor: i % 2,
                episode: i / 2,
                step: 0,
                reward: i as f32 * 0.5,
                terminal: true,
                last: true,
                horizon: 3,
                acting: Acting::HEURISTIC,
                ..Default::default()
            };
            t.state[67] = -(i as f32);
            buffer.push(t);
        }
        let mut cut = Cut::default();
        cut.add(EpisodeId {
            actor: 0,
            generation: 0,
            episode: 3,
        });
        cut.add(EpisodeId {
            actor: 1,
            generation: 0,
            episode: 4,
        });
        let mut rng = Rng::new(5);
        rng.normal();
        let dir = std::env::temp_dir().join(format!("snapshot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("replay.bin");
        // Actor 0's episode 4 is past the cut: left out.
        assert_eq!(write(&path, &buffer, &rng, &cut).unwrap(), 7);
        let s = read(&path).unwrap();
        let want: Vec<Transition> = buffer
            .iter()
            .copied()
            .filter(|t| !(t.actor == 0 && t.episode == 4))
            .collect();
        assert_eq!(s.transitions, want);
        assert_eq!((s.rng, s.cut), (rng, cut));
        assert_eq!(check(&path).unwrap(), 7);
        // A truncated file is refused, naming it.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
        let err = read(&path).unwrap_err().to_string();
        assert!(
            err.contains("replay.bin") && err.contains("file ends at 6"),
            "{err}"
        );
        assert!(check(&path).unwrap_err().to_string().contains("replay.bin"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
