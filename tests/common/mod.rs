//! Shared test helpers.

use proptest::test_runner::{Config, RngSeed};

/// Proptest configuration with a pinned seed: `COLORMARK_PROPTEST_SEED` (CI sets 0),
/// else 0, so every run tries the same cases; set another number to explore.
pub fn proptest_config(cases: u32) -> Config {
    let seed = std::env::var("COLORMARK_PROPTEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    }
}
