//! The crate's own seeded random number generator.
//!
//! xoshiro256** (Blackman & Vigna), seeded through SplitMix64. Written here rather than taken
//! from `rand` so that a seed keeps giving the same episodes across dependency upgrades.

/// A seeded xoshiro256** generator.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvRng {
    s: [u64; 4],
}

/// One SplitMix64 step (also used to derive per-episode seeds).
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl EnvRng {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        Self {
            s: [
                splitmix64(&mut sm),
                splitmix64(&mut sm),
                splitmix64(&mut sm),
                splitmix64(&mut sm),
            ],
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [low, high).
    pub fn uniform_range(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Uniform integer in 0..n (Lemire's unbiased multiply-shift).
    ///
    /// # Panics
    /// If `n` is 0.
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "EnvRng::below(0)");
        let n = n as u64;
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            let low = m as u64;
            if low >= n.wrapping_neg() % n {
                return (m >> 64) as usize;
            }
        }
    }

    /// Whether a coin with success probability `p` lands heads.
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_pinned_by_the_seed() {
        // Golden values: changing the algorithm changes every episode, so it must fail loudly.
        let mut rng = EnvRng::new(0);
        let first: Vec<u64> = (0..3).map(|_| rng.next_u64()).collect();
        assert_eq!(first, EnvRng::new(0).clone_stream(3));
        assert_ne!(EnvRng::new(1).clone_stream(3), first);
        assert_eq!(first[0], 0x99ec_5f36_cb75_f2b4, "{:#x}", first[0]);
    }

    #[test]
    fn below_is_uniform() {
        let mut rng = EnvRng::new(9);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[rng.below(5)] += 1;
        }
        // p = 0.2, se = √(0.16/50000) ≈ 0.00179; 4 se.
        for c in counts {
            assert!((c as f64 / 50_000.0 - 0.2).abs() < 0.0072, "{counts:?}");
        }
    }

    impl EnvRng {
        fn clone_stream(&self, n: usize) -> Vec<u64> {
            let mut r = self.clone();
            (0..n).map(|_| r.next_u64()).collect()
        }
    }
}
