//! Compacted checkpoints (`learner compact`): the replay of a train-local checkpoint kept
//! as the episodes in it were acted instead of transition by transition. An episode's
//! reset seed follows from the master seed and its index and the env is deterministic, so
//! its actions, who took them and its skill are all it takes to play it again: ~19 bytes
//! per env step instead of `replay.bin`'s 704. `train-local --resume` rebuilds
//! `replay.bin` from the log before it reads the checkpoint, so the run goes on exactly as
//! from the full one.
//!
//! Compaction plays every episode again and compares it with the stored transitions bit
//! for bit; one that differs or is not whole (the oldest, once FIFO eviction has cut into
//! it; demonstrations) is kept as raw transitions. Each replayed episode carries a hash of
//! its transitions, so a rebuild whose physics come out differently (another build or
//! machine) is refused rather than trained on.

use crate::pending::Pending;
use crate::trainer::Trainer;
use actor::acting::replay_episode;
use actor::env::{self, Env};
use anyhow::Context;
use common::checkpoints;
use common::cli::BadInput;
use common::cut::Cut;
use common::transition::{Acting, EpisodeId, SKILL_DIM};
use common::{seeds, Config, Rng, Transition};
use flate2::{read::GzDecoder, write::GzEncoder, Compression};
use replay::snapshot::{self, RECORD};
use replay::ReplayBuffer;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// The compacted replay of a checkpoint, in place of its `replay.bin`.
const LOG: &str = checkpoints::COMPACTED_REPLAY;
const MAGIC: &[u8; 8] = b"EBERLOG1";

/// The log's header (JSON after the magic): the replay's sampling stream and cut, as
/// `replay.bin` holds them, and the size of what follows.
#[derive(serde::Serialize, serde::Deserialize)]
struct Header {
    rng: [u64; 6],
    cut: Cut,
    action_dim: usize,
    groups: u64,
}

/// One episode's transitions in replay, consecutive in FIFO order.
enum Group {
    Raw(Vec<Transition>),
    Acted(Acted),
}

/// An episode as acted: enough to play it again.
struct Acted {
    id: EpisodeId,
    skill: [f32; SKILL_DIM],
    acting: Vec<Acting>,
    /// One `action_dim` row per step.
    actions: Vec<f32>,
    /// [`hash`] of the transitions it becomes in replay.
    hash: u64,
}

/// What `learner compact` did.
#[derive(Debug, serde::Serialize)]
pub struct Compacted {
    pub checkpoint: PathBuf,
    pub transitions: u64,
    pub replayed_episodes: u64,
    pub raw_episodes: u64,
    pub bytes_before: u64,
    pub bytes_after: u64,
}

/// FNV-1a over the transitions as `replay.bin` stores them.
fn hash(ts: &[Transition]) -> u64 {
    let mut bytes = Vec::with_capacity(ts.len() * RECORD);
    for t in ts {
        snapshot::encode(t, &mut bytes);
    }
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Plays `a` again: the transitions of its episode as replay received them.
fn replay(cfg: &Config, env: &mut dyn Env, a: &Acted) -> Vec<Transition> {
    let seed = seeds::episode_seed(cfg.run.seed, a.id.actor, a.id.episode as u64);
    let mut ts = replay_episode(env, seed, a.id, &a.skill, &a.acting, &a.actions);
    actor::episode_data::prepare(cfg, &mut ts, seed);
    ts
}

/// `ts` (one episode's transitions) as acted, if playing it again gives them bit for bit.
fn acted(cfg: &Config, env: &mut dyn Env, ts: &[Transition]) -> Option<Acted> {
    let dim = env.spec().action_dim;
    let plain: Vec<&Transition> = ts.iter().filter(|t| !t.relabelled).collect();
    let whole = plain.iter().enumerate().all(|(i, t)| t.step == i as u32);
    if !whole || plain.is_empty() {
        return None;
    }
    let a = Acted {
        id: ts[0].episode_id(),
        skill: ts[0].skill,
        acting: plain.iter().map(|t| t.acting).collect(),
        actions: plain
            .iter()
            .flat_map(|t| t.action[..dim].to_vec())
            .collect(),
        hash: hash(ts),
    };
    (replay(cfg, env, &a) == ts).then_some(a)
}

/// The config of the run in `run_dir` and its latest checkpoint (checked as a resume checks
/// it), refused unless train-local wrote it.
fn train_local_checkpoint(run_dir: &Path) -> anyhow::Result<(Config, PathBuf)> {
    let cfg = crate::run_dir::resume_config(run_dir, &[])?;
    let checkpoint = Trainer::read_checkpoint(&cfg, run_dir)?;
    if Pending::read(&checkpoint.state.runtime).is_err() {
        return Err(BadInput(format!(
            "{}: runtime: not a train-local checkpoint (only those can be compacted)",
            checkpoint.dir.join("resume.json").display()
        ))
        .into());
    }
    Ok((cfg, checkpoint.dir))
}

/// Compacts the latest checkpoint of the train-local run in `run_dir` (which no process
/// may be writing) and deletes the others.
pub fn compact(run_dir: &Path) -> anyhow::Result<Compacted> {
    common::run_lock::lock(run_dir)?;
    let (cfg, dir) = train_local_checkpoint(run_dir)?;
    let (bin, log) = (dir.join("replay.bin"), dir.join(LOG));
    let snap = snapshot::read(&bin).map_err(|e| BadInput(format!("{e:#}")))?;
    let mut env = env::make(cfg.run.task, &cfg.env);
    let mut groups = Vec::new();
    let (mut replayed, mut raw) = (0, 0);
    for ts in snap
        .transitions
        .chunk_by(|a, b| a.episode_id() == b.episode_id())
    {
        match acted(&cfg, env.as_mut(), ts) {
            Some(a) => {
                replayed += 1;
                groups.push(Group::Acted(a));
            }
            None => {
                raw += 1;
                groups.push(Group::Raw(ts.to_vec()));
            }
        }
    }
    let header = Header {
        rng: snap.rng.state(),
        cut: snap.cut,
        action_dim: env.spec().action_dim,
        groups: groups.len() as u64,
    };
    write(&log, &header, &groups)?;
    let bytes_before = std::fs::metadata(&bin)?.len();
    checkpoints::write_sums(
        &dir.join(checkpoints::SUMS),
        &["learner.safetensors", LOG, "resume.json"],
    )?;
    std::fs::remove_file(&bin)?;
    for e in std::fs::read_dir(run_dir.join("checkpoints"))? {
        let path = e?.path();
        if path.is_dir() && path != dir {
            std::fs::remove_dir_all(&path)?;
        }
    }
    Ok(Compacted {
        checkpoint: dir,
        transitions: snap.transitions.len() as u64,
        replayed_episodes: replayed,
        raw_episodes: raw,
        bytes_before,
        bytes_after: std::fs::metadata(&log)?.len(),
    })
}

/// If the latest checkpoint of the run in `run_dir` is compacted, plays its episodes again
/// into `replay.bin` (checking each against its hash) and makes it a full checkpoint.
pub fn expand(cfg: &Config, run_dir: &Path) -> anyhow::Result<()> {
    let dir = checkpoints::latest(run_dir)?;
    let (bin, log) = (dir.join("replay.bin"), dir.join(LOG));
    if bin.exists() || !log.exists() {
        return Ok(());
    }
    checkpoints::require_sums(&dir.join(checkpoints::SUMS))?;
    let (header, groups) = read(&log)?;
    let mut env = env::make(cfg.run.task, &cfg.env);
    if env.spec().action_dim != header.action_dim {
        return Err(BadInput(format!(
            "{}: action_dim {} in the log, the run's env has {}",
            log.display(),
            header.action_dim,
            env.spec().action_dim
        ))
        .into());
    }
    let mut transitions = Vec::new();
    for g in groups {
        match g {
            Group::Raw(ts) => transitions.extend(ts),
            Group::Acted(a) => {
                let ts = replay(cfg, env.as_mut(), &a);
                if hash(&ts) != a.hash {
                    return Err(BadInput(format!(
                        "{}: episode {} of actor {} plays out differently here than when it was acted (its hash): this build or machine does not reproduce the run's physics",
                        log.display(),
                        a.id.episode,
                        a.id.actor
                    ))
                    .into());
                }
                transitions.extend(ts);
            }
        }
    }
    let mut buffer = ReplayBuffer::new(transitions.len().max(1));
    for t in transitions {
        buffer.push(t);
    }
    snapshot::write(&bin, &buffer, &Rng::from_state(header.rng), &header.cut)?;
    checkpoints::write_sums(
        &dir.join(checkpoints::SUMS),
        &["learner.safetensors", "replay.bin", "resume.json"],
    )?;
    std::fs::remove_file(&log)?;
    tracing::info!(checkpoint = %dir.display(), transitions = buffer.len(), "replay rebuilt from its log");
    Ok(())
}

fn put_u32(w: &mut impl Write, x: u32) -> std::io::Result<()> {
    w.write_all(&x.to_le_bytes())
}

/// Writes the log to `path` through a temporary file.
fn write(path: &Path, header: &Header, groups: &[Group]) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    let file =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut w = GzEncoder::new(BufWriter::new(file), Compression::default());
    w.write_all(MAGIC)?;
    let head = serde_json::to_vec(header)?;
    put_u32(&mut w, head.len() as u32)?;
    w.write_all(&head)?;
    let mut bytes = Vec::new();
    for g in groups {
        bytes.clear();
        match g {
            Group::Raw(ts) => {
                bytes.push(0);
                bytes.extend_from_slice(&(ts.len() as u32).to_le_bytes());
                for t in ts {
                    snapshot::encode(t, &mut bytes);
                }
            }
            Group::Acted(a) => {
                bytes.push(1);
                for x in [a.id.actor, a.id.generation as u32, a.id.episode] {
                    bytes.extend_from_slice(&x.to_le_bytes());
                }
                bytes.extend_from_slice(&(a.acting.len() as u32).to_le_bytes());
                bytes.extend_from_slice(&a.hash.to_le_bytes());
                for x in a.skill.iter().chain(&a.actions) {
                    bytes.extend_from_slice(&x.to_le_bytes());
                }
                bytes.extend(a.acting.iter().map(|who| who.0));
            }
        }
        w.write_all(&bytes)?;
    }
    let file = w.finish()?.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Reads a log [`write`] wrote; fails naming the file if it is not one or is cut short.
fn read(path: &Path) -> anyhow::Result<(Header, Vec<Group>)> {
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut r = GzDecoder::new(BufReader::new(file));
    let bad = |what: &str| BadInput(format!("{}: not a replay log ({what})", path.display()));
    let mut take = |n: usize| -> Result<Vec<u8>, BadInput> {
        let mut buf = vec![0u8; n];
        r.read_exact(&mut buf).map_err(|_| bad("cut short"))?;
        Ok(buf)
    };
    let u32_of = |b: &[u8]| u32::from_le_bytes(b.try_into().expect("4 bytes"));
    let f32s = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect()
    };
    if take(8)? != MAGIC {
        return Err(bad("wrong magic").into());
    }
    let len = u32_of(&take(4)?) as usize;
    let header: Header =
        serde_json::from_slice(&take(len)?).map_err(|e| bad(&format!("header: {e}")))?;
    let mut groups = Vec::with_capacity(header.groups.min(1 << 24) as usize);
    for _ in 0..header.groups {
        let tag = take(1)?[0];
        if tag == 0 {
            let n = u32_of(&take(4)?) as usize;
            let records = take(n * RECORD)?;
            let ts = records
                .chunks_exact(RECORD)
                .map(snapshot::decode)
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| bad("a corrupt transition"))?;
            groups.push(Group::Raw(ts));
        } else if tag == 1 {
            let head = take(24)?;
            let (actor, generation, episode, steps) = (
                u32_of(&head[0..4]),
                u32_of(&head[4..8]) as u8,
                u32_of(&head[8..12]),
                u32_of(&head[12..16]) as usize,
            );
            let hash = u64::from_le_bytes(head[16..24].try_into().expect("8 bytes"));
            let floats = f32s(&take(4 * (SKILL_DIM + steps * header.action_dim))?);
            let mut skill = [0.0; SKILL_DIM];
            skill.copy_from_slice(&floats[..SKILL_DIM]);
            groups.push(Group::Acted(Acted {
                id: EpisodeId {
                    actor,
                    generation,
                    episode,
                },
                skill,
                acting: take(steps)?.into_iter().map(Acting).collect(),
                actions: floats[SKILL_DIM..].to_vec(),
                hash,
            }));
        } else {
            return Err(bad(&format!("group tag {tag}")).into());
        }
    }
    Ok((header, groups))
}
