//! `replay bench-buffer`: in-process insert and 256-batch sample rates of the buffer, and
//! the time to save it into a checkpoint and read it back.

use crate::{snapshot, ReplayBuffer};
use common::cut::Cut;
use common::{Rng, Transition};
use std::time::Instant;

/// What `replay bench-buffer --json` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BufferBench {
    pub capacity: usize,
    pub batch: usize,
    pub transition_bytes: usize,
    pub inserts_per_s: f64,
    pub batches_per_s: f64,
    /// A snapshot of the full buffer (`checkpoints/<n>/replay.bin`): size, write (with
    /// fsync) and read times.
    pub snapshot_bytes: u64,
    pub snapshot_write_s: f64,
    pub snapshot_read_s: f64,
}

/// Inserts `inserts` transitions, samples `batches` batches, then saves the buffer as a
/// snapshot into the temp directory and reads it back.
pub fn bench_buffer(
    capacity: usize,
    batch: usize,
    inserts: u64,
    batches: u64,
) -> anyhow::Result<BufferBench> {
    let mut buffer = ReplayBuffer::new(capacity);
    let mut t = Transition::default();
    let start = Instant::now();
    for i in 0..inserts {
        t.step = i as u32;
        buffer.push(t);
    }
    let insert_s = start.elapsed().as_secs_f64();
    let mut rng = Rng::new(0);
    let mut out = Vec::with_capacity(batch);
    let start = Instant::now();
    let mut checksum = 0u64;
    for _ in 0..batches {
        buffer.sample_into(&mut rng, batch, &mut out);
        checksum = checksum.wrapping_add(out[0].step as u64);
    }
    let sample_s = start.elapsed().as_secs_f64();
    std::hint::black_box(checksum);

    // Every bench transition belongs to episode 0 of actor 0.
    let mut cut = Cut::default();
    cut.episodes[0] = 1;
    let path = std::env::temp_dir().join(format!("bench-replay-{}.bin", std::process::id()));
    let start = Instant::now();
    snapshot::write(&path, &buffer, &rng, &cut)?;
    let snapshot_write_s = start.elapsed().as_secs_f64();
    let snapshot_bytes = std::fs::metadata(&path)?.len();
    let start = Instant::now();
    let read = snapshot::read(&path);
    let snapshot_read_s = start.elapsed().as_secs_f64();
    std::fs::remove_file(&path)?;
    anyhow::ensure!(
        read?.transitions.len() == buffer.len(),
        "the snapshot read back differs in size"
    );
    Ok(BufferBench {
        capacity,
        batch,
        transition_bytes: std::mem::size_of::<Transition>(),
        inserts_per_s: inserts as f64 / insert_s,
        batches_per_s: batches as f64 / sample_s,
        snapshot_bytes,
        snapshot_write_s,
        snapshot_read_s,
    })
}
