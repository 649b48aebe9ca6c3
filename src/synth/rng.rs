//! Deterministic randomness for layout, noise and terrain: seeded streams and
//! position hashes.

/// A seeded stream of random numbers for layout and noise: fastrand's generator
/// (wyrand) with the few draws the renderer needs. One seed gives one stream on
/// every platform, so a scene is reproducible from its spec.
pub(super) struct Stream(fastrand::Rng);

impl Stream {
    pub(super) fn new(seed: u64) -> Self {
        Self(fastrand::Rng::with_seed(seed))
    }

    pub(super) fn next_u64(&mut self) -> u64 {
        self.0.u64(..)
    }

    /// Uniform in [0, 1).
    pub(super) fn next_f64(&mut self) -> f64 {
        self.0.f64()
    }

    pub(super) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Standard normal by Box–Muller.
    pub(super) fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64(); // in (0, 1], so ln is finite
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

// Stateless hashes: seeds for per-row streams and values at lattice nodes, so
// that a value depends on its position alone (not on the order rows are drawn in).

/// SplitMix64's output function: a bijective avalanche of 64 bits.
pub(super) fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash of a seed and two integers, for lattice values and per-cell choices.
pub(super) fn hash2(seed: u64, i: i64, j: i64) -> u64 {
    mix(seed
        ^ mix((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)))
}

pub(super) fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}
