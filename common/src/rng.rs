//! A small, fast, seedable RNG (xoshiro256++ seeded through SplitMix64).
//!
//! Written here rather than taken from `rand` so that the exact stream is part of this
//! project: one master seed derives every other stream (`derive`), and a run is
//! reproducible across dependency upgrades.

/// xoshiro256++ generator.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
    /// The second value of the last Box-Muller pair, not yet returned.
    spare: Option<u64>,
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator whose whole stream is determined by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        Self {
            s: [
                splitmix64(&mut x),
                splitmix64(&mut x),
                splitmix64(&mut x),
                splitmix64(&mut x),
            ],
            spare: None,
        }
    }

    /// An independent stream for a named purpose (`stream`), e.g. one per actor or per
    /// episode, derived from `seed` alone.
    pub fn derive(seed: u64, stream: u64) -> Self {
        let mut x = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        Self::new(splitmix64(&mut x))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = (self.s[0].wrapping_add(self.s[3]))
            .rotate_left(23)
            .wrapping_add(self.s[0]);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n); `n` must be positive.
    pub fn below(&mut self, n: u64) -> u64 {
        // Lemire's multiply-shift; the bias for n << 2^64 is negligible for sampling.
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }

    /// The generator's whole state (for checkpoints): the four words, then whether a
    /// spare normal is pending and its bits.
    pub fn state(&self) -> [u64; 6] {
        let [a, b, c, d] = self.s;
        [
            a,
            b,
            c,
            d,
            self.spare.is_some() as u64,
            self.spare.unwrap_or(0),
        ]
    }

    /// The generator [`Self::state`] returned.
    pub fn from_state(st: [u64; 6]) -> Self {
        Self {
            s: [st[0], st[1], st[2], st[3]],
            spare: (st[4] != 0).then_some(st[5]),
        }
    }

    /// Standard normal (Marsaglia's polar method: two values per accepted pair, no trig).
    pub fn normal(&mut self) -> f64 {
        if let Some(bits) = self.spare.take() {
            return f64::from_bits(bits);
        }
        loop {
            let x = 2.0 * self.uniform() - 1.0;
            let y = 2.0 * self.uniform() - 1.0;
            let r2 = x * x + y * y;
            if r2 > 0.0 && r2 < 1.0 {
                let f = (-2.0 * r2.ln() / r2).sqrt();
                self.spare = Some((y * f).to_bits());
                return x * f;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_streams_differ() {
        let a: Vec<u64> = (0..8).map(|_| Rng::new(7).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut x = Rng::derive(7, 0);
        let mut y = Rng::derive(7, 1);
        assert_ne!(x.next_u64(), y.next_u64());
    }

    #[test]
    fn state_round_trips_mid_normal_pair() {
        let mut r = Rng::new(3);
        r.normal(); // leaves a spare
        let mut copy = Rng::from_state(r.state());
        assert_eq!(copy, r);
        assert_eq!(copy.normal(), r.normal());
        assert_eq!(copy.next_u64(), r.next_u64());
    }

    #[test]
    fn moments_are_right() {
        let mut r = Rng::new(1);
        let n = 200_000;
        let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            su += r.uniform();
            let g = r.normal();
            sn += g;
            sn2 += g * g;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.01);
        assert!((sn / n).abs() < 0.01);
        assert!((sn2 / n - 1.0).abs() < 0.02);
        assert!((0..1000).all(|_| r.below(10) < 10));
    }
}
