//! Seeds derived from seeds: one per view, frame or RANSAC task from a run's seed, so that every
//! random stream is reproducible and distinct from its neighbours.

/// ⌊2⁶⁴/φ⌋ made odd (SplitMix64's increment, Fibonacci hashing): multiplying an index by it
/// spreads consecutive indices over the whole word.
pub const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The seed of item `index` of a stream seeded by `seed`: `seed ⊕ index·γ` (wrapping). Views,
/// OOD corruptions and RANSAC tasks draw their generators from it.
#[must_use]
pub const fn for_index(seed: u64, index: u64) -> u64 {
    seed ^ index.wrapping_mul(GOLDEN_GAMMA)
}

/// The seed of the `n`-th frame of a sensor seeded by `seed`: `seed·γ + n` (wrapping), so two
/// sensors with nearby seeds share no frame seed for 2⁶⁴/γ frames.
#[must_use]
pub const fn for_frame(seed: u64, n: u64) -> u64 {
    seed.wrapping_mul(GOLDEN_GAMMA).wrapping_add(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The formulas the call sites wrote out before (the lockstep demo is bit-identical).
    #[test]
    fn derived_seeds_are_the_documented_formulas() {
        assert_eq!(for_index(0, 0), 0);
        assert_eq!(for_index(7, 1), 7 ^ 0x9E37_79B9_7F4A_7C15);
        assert_eq!(for_index(u64::MAX, 2), u64::MAX ^ 0x3C6E_F372_FE94_F82A);
        assert_eq!(for_frame(1, 5), 0x9E37_79B9_7F4A_7C15 + 5);
        assert_eq!(for_frame(3, 0), 3u64.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    }
}
