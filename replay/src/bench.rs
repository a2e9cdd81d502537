//! `replay bench-buffer`: in-process insert and 256-batch sample rates of the buffer.

use crate::ReplayBuffer;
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
}

/// Inserts `inserts` transitions, then samples `batches` batches.
pub fn bench_buffer(capacity: usize, batch: usize, inserts: u64, batches: u64) -> BufferBench {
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
    BufferBench {
        capacity,
        batch,
        transition_bytes: std::mem::size_of::<Transition>(),
        inserts_per_s: inserts as f64 / insert_s,
        batches_per_s: batches as f64 / sample_s,
    }
}
