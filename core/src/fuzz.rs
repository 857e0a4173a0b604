//! [`Mutator`] and [`fuzz`]: seeded, bounded mutation fuzzing of the decoders on stable Rust
//! (issue #15, item 17) — the tests' `fuzz_*` targets and anyone's longer runs share it.
//!
//! Each case is a real, valid input (a corpus file or an encoded message) with a few mutations
//! chosen for what breaks decoders: bit flips, bytes set to boundary values, little-endian
//! lengths overwritten with 0, 1, 2³¹−1, 2³²−1, 2⁶³−1 or 2⁶⁴−1, truncation, duplicated and
//! deleted spans, splices from elsewhere in the input. The same seed gives the same cases
//! (reproducible: a failure prints its seed and case index). Written by hand because what is
//! needed is ~100 lines: `cargo fuzz` needs nightly and `bolero`/`arbitrary` generate structured
//! values, not mutations of a real file's bytes; for coverage-guided runs see the README
//! (fuzz targets are this module's `fuzz` closures).

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Values that hit length, count and sign checks when written over a field.
const BOUNDARY_U64: [u64; 10] = [
    0,
    1,
    0x7f,
    0xff,
    0xffff,
    0x7fff_ffff,
    0xffff_ffff,
    0x1_0000_0000,
    i64::MAX as u64,
    u64::MAX,
];

/// A seeded mutator of byte strings.
pub struct Mutator {
    rng: ChaCha8Rng,
}

impl Mutator {
    /// A mutator whose cases depend only on `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// `input` with 1–4 mutations applied (never longer than twice the input plus 64 bytes).
    pub fn mutate(&mut self, input: &[u8]) -> Vec<u8> {
        let mut out = input.to_vec();
        let n = self.rng.random_range(1..=4);
        for _ in 0..n {
            self.mutate_once(&mut out, input.len() * 2 + 64);
        }
        out
    }

    fn mutate_once(&mut self, out: &mut Vec<u8>, max_len: usize) {
        if out.is_empty() {
            out.push(self.rng.random());
            return;
        }
        let len = out.len();
        let at = self.rng.random_range(0..len);
        match self.rng.random_range(0..8) {
            0 => out[at] ^= 1 << self.rng.random_range(0..8),
            1 => out[at] = [0u8, 1, 0x7f, 0x80, 0xff][self.rng.random_range(0..5)],
            2 | 3 => {
                // A length or count field: a boundary value over 4 or 8 bytes, little-endian
                // (the formats here are LE) — or big-endian now and then.
                let v = BOUNDARY_U64[self.rng.random_range(0..BOUNDARY_U64.len())];
                let width = if self.rng.random_bool(0.5) { 4 } else { 8 };
                let bytes = if self.rng.random_bool(0.8) {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                };
                let src = if width == 4 && bytes[0..4] == [0; 4] {
                    &bytes[4..8]
                } else {
                    &bytes[..width]
                };
                for (k, b) in src.iter().enumerate() {
                    if let Some(slot) = out.get_mut(at + k) {
                        *slot = *b;
                    }
                }
            }
            4 => out.truncate(at),
            5 => {
                let end = (at + self.rng.random_range(1..=64)).min(len);
                out.drain(at..end);
            }
            6 if len < max_len => {
                // Duplicate a span in place (repeated records, a count one too high).
                let end = (at + self.rng.random_range(1..=64)).min(len);
                let span: Vec<u8> = out[at..end].to_vec();
                let room = max_len - len;
                let take = span.len().min(room);
                let dst = self.rng.random_range(0..=len);
                out.splice(dst..dst, span[..take].iter().copied());
            }
            _ => {
                // Overwrite with bytes from elsewhere in the input (a header where data was).
                let from = self.rng.random_range(0..len);
                let n = self.rng.random_range(1..=16).min(len - from).min(len - at);
                let span: Vec<u8> = out[from..from + n].to_vec();
                out[at..at + n].copy_from_slice(&span);
            }
        }
    }
}

/// Each target's time budget: `SPIRIT_FUZZ_SECS` (seconds, positive) if set, else `default`.
/// The test command keeps the default; longer runs set the variable.
pub fn budget_from_env(default: Duration) -> Duration {
    std::env::var("SPIRIT_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .map_or(default, Duration::from_secs_f64)
}

/// What one target's run did.
#[derive(Debug, Clone, PartialEq)]
pub struct FuzzReport {
    /// Target name.
    pub target: String,
    /// Cases run.
    pub cases: u64,
    /// Cases the decoder accepted (the rest were errors, as they should mostly be).
    pub accepted: u64,
    /// The slowest case (ms).
    pub slowest_case_ms: f64,
}

/// Runs `target` on mutations of `corpus` (round-robin) for `budget` or `max_cases`, whichever
/// comes first. `target` returns whether the decoder accepted the input, or an error message
/// when an invariant broke (the run stops, naming the seed and case); a panic propagates with
/// the case's seed and index printed first. A case slower than `hang` is a failure.
pub fn fuzz(
    target: &str,
    corpus: &[Vec<u8>],
    seed: u64,
    budget: Duration,
    max_cases: u64,
    hang: Duration,
    mut run: impl FnMut(&[u8]) -> Result<bool, String>,
) -> Result<FuzzReport, String> {
    if corpus.is_empty() {
        return Err(format!("{target}: empty corpus"));
    }
    let mut mutator = Mutator::new(seed);
    let start = Instant::now();
    let mut report = FuzzReport {
        target: target.to_string(),
        cases: 0,
        accepted: 0,
        slowest_case_ms: 0.0,
    };
    while start.elapsed() < budget && report.cases < max_cases {
        let base = &corpus[(report.cases % corpus.len() as u64) as usize];
        let case = mutator.mutate(base);
        let t = Instant::now();
        let outcome = {
            // Name the case before a panic unwinds out of the decoder.
            struct Announce<'a>(&'a str, u64, u64, bool);
            impl Drop for Announce<'_> {
                fn drop(&mut self) {
                    if !self.3 {
                        eprintln!(
                            "fuzz {}: panicked on case {} of seed {}",
                            self.0, self.1, self.2
                        );
                    }
                }
            }
            let mut guard = Announce(target, report.cases, seed, false);
            let r = run(&case);
            guard.3 = true;
            r
        };
        let took = t.elapsed();
        report.slowest_case_ms = report.slowest_case_ms.max(took.as_secs_f64() * 1e3);
        if took > hang {
            return Err(format!(
                "{target}: case {} of seed {seed} took {took:?} (> {hang:?}): a hang",
                report.cases
            ));
        }
        match outcome {
            Ok(true) => report.accepted += 1,
            Ok(false) => {}
            Err(e) => {
                return Err(format!(
                    "{target}: case {} of seed {seed} broke an invariant: {e}",
                    report.cases
                ));
            }
        }
        report.cases += 1;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_are_seeded_bounded_and_change_the_input() {
        let input: Vec<u8> = (0..200u8).collect();
        let a: Vec<_> = {
            let mut m = Mutator::new(3);
            (0..50).map(|_| m.mutate(&input)).collect()
        };
        let b: Vec<_> = {
            let mut m = Mutator::new(3);
            (0..50).map(|_| m.mutate(&input)).collect()
        };
        assert_eq!(a, b, "same seed, same cases");
        assert!(a.iter().all(|c| c.len() <= input.len() * 2 + 64));
        assert!(a.iter().filter(|c| **c != input).count() >= 45);
        // Boundary lengths are written somewhere in some case.
        assert!(
            a.iter()
                .any(|c| c.windows(4).any(|w| w == [0xff, 0xff, 0xff, 0xff]))
        );
    }

    #[test]
    fn a_broken_invariant_and_a_hang_are_failures() {
        let corpus = vec![vec![1u8, 2, 3]];
        let r = fuzz(
            "always-ok",
            &corpus,
            1,
            Duration::from_secs(5),
            100,
            Duration::from_secs(1),
            |_| Ok(true),
        )
        .expect("runs");
        assert_eq!((r.cases, r.accepted), (100, 100));
        let e = fuzz(
            "breaks",
            &corpus,
            1,
            Duration::from_secs(5),
            100,
            Duration::from_secs(1),
            |c| {
                if c.len() > 3 {
                    Err("grew".into())
                } else {
                    Ok(false)
                }
            },
        )
        .expect_err("an invariant broke");
        assert!(e.contains("seed 1") && e.contains("grew"), "{e}");
        let e = fuzz(
            "slow",
            &corpus,
            1,
            Duration::from_secs(5),
            3,
            Duration::from_millis(1),
            |_| {
                std::thread::sleep(Duration::from_millis(5));
                Ok(false)
            },
        )
        .expect_err("a hang");
        assert!(e.contains("hang"), "{e}");
        assert!(
            fuzz("none", &[], 1, Duration::ZERO, 1, Duration::ZERO, |_| Ok(
                true
            ))
            .is_err()
        );
    }
}
