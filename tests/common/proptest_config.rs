//! The one proptest configuration of the test suite: a fixed seed, so that
//! `cargo test` gives the same result twice, with knobs for long local runs.
//! Included by `tests/common/mod.rs` and, through `#[path]`, by the test
//! files that do not use the rest of `common`.
#![allow(dead_code)]

use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};

/// The seed of every property test's random generator unless
/// `PROPTEST_RNG_SEED` says otherwise: a run gives the same result twice.
pub const PROPTEST_SEED: u64 = 20261221;

/// proptest configuration: `cases` cases (or `PROPTEST_CASES` when set, for
/// deeper runs), the fixed seed [`PROPTEST_SEED`] (or `PROPTEST_RNG_SEED`
/// when set: `PROPTEST_RNG_SEED=$RANDOM PROPTEST_CASES=5000 cargo test`
/// explores new cases locally), failures persisted under
/// tests/proptest-regressions/ (replayed first by every later run).
pub fn config(cases: u32) -> Config {
    config_in(cases, "tests/proptest-regressions/persisted.txt")
}

/// [`config`] with failures persisted in `file` (relative to the crate).
pub fn config_in(cases: u32, file: &'static str) -> Config {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    // Config::default() reads PROPTEST_RNG_SEED; without it the seed is
    // random, which CI must not be.
    let base = Config::default();
    let rng_seed = match base.rng_seed {
        RngSeed::Random => RngSeed::Fixed(PROPTEST_SEED),
        fixed => fixed,
    };
    Config {
        cases,
        rng_seed,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(file))),
        ..base
    }
}
