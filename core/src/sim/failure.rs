//! [`FailureSchedule`]: when and how the simulated system is made to fail (issue #3's failure
//! injection; paper §VI, user-study set 2).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cloud::PointCloud;
use crate::twin::displace_fraction;

/// What goes wrong during a failure window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// The depth cloud is perturbed with Gaussian noise (the paper's manual perception failure).
    NoiseBurst,
    /// The sensor delivers nothing.
    DeadSensor,
}

/// One failure: `[onset, onset + duration)` in ns from the scenario start.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FailureWindow {
    /// Start (ns after the scenario start).
    pub onset_ns: i64,
    /// Length (ns).
    pub duration_ns: i64,
    /// What fails.
    pub kind: FailureKind,
}

impl FailureWindow {
    /// End (exclusive, ns after the scenario start).
    pub fn end_ns(&self) -> i64 {
        self.onset_ns + self.duration_ns
    }

    /// Whether `t_ns` (from the scenario start) falls inside.
    pub fn contains(&self, t_ns: i64) -> bool {
        (self.onset_ns..self.end_ns()).contains(&t_ns)
    }
}

/// The strength of a noise burst: a fraction of the points displaced by `N(0, std²)` per axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseParams {
    /// Fraction of points perturbed, in [0, 1].
    pub fraction: f64,
    /// Standard deviation per axis (m).
    pub std_m: f64,
}

impl Default for NoiseParams {
    /// Half the points, 10 cm: inside the range of the paper's OOD study (σ up to 0.5 m), fixed
    /// rather than drawn so that every injected failure is a real one.
    fn default() -> Self {
        Self {
            fraction: 0.5,
            std_m: 0.1,
        }
    }
}

/// The user study's emulated consequence of a perception failure: a sinusoidal disturbance of the
/// virtual fixture's target (paper §VI: 10 Hz, 0.1 m), applied while a failure is active.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FixtureDisturbance {
    /// Amplitude (m).
    pub amplitude_m: f64,
    /// Frequency (Hz).
    pub frequency_hz: f64,
}

impl FixtureDisturbance {
    /// The paper's 10 Hz, 0.1 m.
    pub const USER_STUDY: Self = Self {
        amplitude_m: 0.1,
        frequency_hz: 10.0,
    };

    /// The target offset at `t_ns` after the failure's onset (m, world axes), along the diagonal
    /// of the horizontal plane and vertical, so no task is immune to it.
    pub fn offset_m(&self, since_onset_ns: i64) -> Vector3<f64> {
        let phase = std::f64::consts::TAU * self.frequency_hz * since_onset_ns as f64 * 1e-9;
        Vector3::new(1.0, 1.0, 1.0).normalize() * (self.amplitude_m * phase.sin())
    }
}

/// The failure windows of one run, with their strength.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FailureSchedule {
    /// Windows, sorted by onset, not overlapping.
    pub windows: Vec<FailureWindow>,
    /// Noise of [`FailureKind::NoiseBurst`] windows.
    pub noise: NoiseParams,
    /// The virtual-fixture disturbance during failures, if emulated.
    pub fixture: Option<FixtureDisturbance>,
}

impl FailureSchedule {
    /// No failures.
    pub fn none() -> Self {
        Self::default()
    }

    /// `kind` failures of `duration_ns` every `period_ns`, the first at `first_ns`, none starting
    /// after `until_ns`.
    pub fn periodic(
        first_ns: i64,
        period_ns: i64,
        duration_ns: i64,
        until_ns: i64,
        kind: FailureKind,
    ) -> Self {
        let mut windows = Vec::new();
        let mut t = first_ns;
        while t <= until_ns && period_ns > 0 {
            windows.push(FailureWindow {
                onset_ns: t,
                duration_ns: duration_ns.min(period_ns),
                kind,
            });
            t += period_ns;
        }
        Self {
            windows,
            ..Self::default()
        }
    }

    /// Failures at random: gaps drawn uniformly in `[min_gap_ns, 2·min_gap_ns]`, durations in
    /// `[duration_ns / 2, duration_ns]`, kinds mixed (3 noise bursts to 1 dead sensor). Seeded.
    pub fn random(seed: u64, min_gap_ns: i64, duration_ns: i64, until_ns: i64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut windows = Vec::new();
        let mut t = 0;
        loop {
            t += rng.random_range(min_gap_ns.max(1)..=2 * min_gap_ns.max(1));
            if t > until_ns {
                break;
            }
            let d = rng.random_range((duration_ns / 2).max(1)..=duration_ns.max(1));
            let kind = if rng.random_range(0..4) == 0 {
                FailureKind::DeadSensor
            } else {
                FailureKind::NoiseBurst
            };
            windows.push(FailureWindow {
                onset_ns: t,
                duration_ns: d,
                kind,
            });
            t += d;
        }
        Self {
            windows,
            ..Self::default()
        }
    }

    /// The window active at `t_ns` after the scenario start, if any.
    pub fn active(&self, t_ns: i64) -> Option<&FailureWindow> {
        self.windows.iter().find(|w| w.contains(t_ns))
    }

    /// The fixture-target offset at `t_ns` (zero outside failures or without emulation).
    pub fn fixture_offset_m(&self, t_ns: i64) -> Vector3<f64> {
        match (self.fixture, self.active(t_ns)) {
            (Some(f), Some(w)) => f.offset_m(t_ns - w.onset_ns),
            _ => Vector3::zeros(),
        }
    }
}

/// `cloud` with a `fraction` of its points displaced by `N(0, std²)` per axis. Seeded.
pub fn add_noise(cloud: &PointCloud, noise: &NoiseParams, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    displace_fraction(
        cloud,
        noise.fraction,
        &Vector3::zeros(),
        noise.std_m,
        &mut rng,
    )
}
