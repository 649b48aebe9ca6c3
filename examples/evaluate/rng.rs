//! Every scene's own seed, hashed from the run seed and the scene's place in the
//! plan, and the seeded stream (fastrand) its random conditions are drawn from, so
//! every scene of a run is reproducible from its seed alone.

/// A seeded stream of random numbers with the draws the evaluation needs.
pub struct Stream(fastrand::Rng);

/// Stream's output function (Steele, Lea & Flood 2014): a bijective
/// avalanche of 64 bits, used to hash seeds.
pub fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of scene `index` of point `point` of set `set`, from the run's seed.
pub fn scene_seed(run_seed: u64, set: u64, point: u64, index: u64) -> u64 {
    mix(
        mix(mix(run_seed ^ 0x6576_616c_7561_7465) ^ set.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            ^ point.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ index.wrapping_mul(0x1656_67B1_9E37_79F9),
    )
}

impl Stream {
    /// A stream from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(fastrand::Rng::with_seed(seed))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.u64(..)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0.f64()
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in lo..=hi (lo when hi < lo).
    pub fn int(&mut self, lo: u64, hi: u64) -> u64 {
        if hi <= lo {
            return lo;
        }
        self.0.u64(lo..=hi)
    }

    /// A direction uniform on the unit sphere.
    pub fn unit_vector(&mut self) -> [f64; 3] {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        [r * phi.cos(), r * phi.sin(), z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_in_range() {
        let mut a = Stream::new(7);
        let mut b = Stream::new(7);
        for _ in 0..1000 {
            let x = a.range(2.0, 3.0);
            assert_eq!(x, b.range(2.0, 3.0));
            assert!((2.0..3.0).contains(&x));
            assert!((4..=6).contains(&a.int(4, 6)));
            b.int(4, 6);
        }
        assert_ne!(scene_seed(1, 0, 0, 0), scene_seed(1, 0, 0, 1));
    }
}
