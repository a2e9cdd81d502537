//! A fixed-capacity FIFO ring buffer with uniform sampling (with replacement, as in
//! Stable-Baselines3 and CleanRL), driven by the run's seeded RNG.

use common::Rng;

/// FIFO replay buffer: once full, each insert evicts the oldest item.
#[derive(Clone, Debug)]
pub struct ReplayBuffer<T> {
    items: Vec<T>,
    capacity: usize,
    /// Where the next insert goes once the buffer is full (the oldest item).
    head: usize,
    inserted: u64,
}

impl<T: Copy> ReplayBuffer<T> {
    /// An empty buffer holding at most `capacity` (>= 1) items.
    pub fn new(capacity: usize) -> Self {
        assert!(capacity >= 1, "replay capacity must be at least 1");
        Self {
            items: Vec::with_capacity(capacity),
            capacity,
            head: 0,
            inserted: 0,
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Items inserted since creation; `inserted() - len()` were evicted.
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// Inserts `item`; returns the evicted oldest item when the buffer was full.
    pub fn push(&mut self, item: T) -> Option<T> {
        self.inserted += 1;
        if self.items.len() < self.capacity {
            self.items.push(item);
            None
        } else {
            let old = std::mem::replace(&mut self.items[self.head], item);
            self.head = (self.head + 1) % self.capacity;
            Some(old)
        }
    }

    /// Appends `batch` items drawn uniformly with replacement to `out` (cleared first).
    /// Returns false (and leaves `out` empty) when the buffer is empty.
    pub fn sample_into(&self, rng: &mut Rng, batch: usize, out: &mut Vec<T>) -> bool {
        out.clear();
        if self.items.is_empty() {
            return false;
        }
        let n = self.items.len() as u64;
        out.extend((0..batch).map(|_| self.items[rng.below(n) as usize]));
        true
    }

    /// The items from oldest to newest.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        let (newer, older) = self.items.split_at(self.head);
        older.iter().chain(newer.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_evicts_the_oldest() {
        let mut b = ReplayBuffer::new(3);
        assert_eq!(b.push(1), None);
        b.push(2);
        b.push(3);
        assert_eq!(b.push(4), Some(1));
        assert_eq!(b.push(5), Some(2));
        assert_eq!(b.iter().copied().collect::<Vec<_>>(), vec![3, 4, 5]);
        assert_eq!((b.len(), b.inserted()), (3, 5));
    }

    #[test]
    fn sampling_is_uniform_and_seeded() {
        let mut b = ReplayBuffer::new(10);
        let mut out = Vec::new();
        assert!(!b.sample_into(&mut Rng::new(1), 4, &mut out) && out.is_empty());
        for i in 0..25 {
            b.push(i);
        }
        let mut counts = [0u32; 25];
        let mut rng = Rng::new(9);
        for _ in 0..2000 {
            assert!(b.sample_into(&mut rng, 256, &mut out));
            assert_eq!(out.len(), 256);
            for &x in &out {
                counts[x as usize] += 1;
            }
        }
        assert!(
            counts[..15].iter().all(|&c| c == 0),
            "evicted items are never sampled"
        );
        let expect = 2000.0 * 256.0 / 10.0;
        assert!(counts[15..]
            .iter()
            .all(|&c| (c as f64 - expect).abs() < 0.05 * expect));
        let (mut a, mut c) = (Vec::new(), Vec::new());
        b.sample_into(&mut Rng::new(3), 256, &mut a);
        b.sample_into(&mut Rng::new(3), 256, &mut c);
        assert_eq!(a, c, "same seed, same batch");
    }
}
