//! [`Scenario`], [`ScenarioConfig`]: what a demo run does — which scenario, SPIRIT or the
//! vanilla-VF baseline, the seed, the sensor rate, the delay and the failure schedule.

use super::failure::{FailureKind, FailureSchedule, FailureWindow, FixtureDisturbance};

/// The demo's scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Scenario {
    /// No failures: the four tasks under shared autonomy.
    Nominal,
    /// Perception failures (noise bursts, a dead sensor) injected on a schedule.
    Failures,
    /// The user study's second set: vanilla-VF vs SPIRIT under persistent perception failures.
    Set2,
}

/// Shared control with uncertainty (SPIRIT) or the baseline without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// α from tr Σ vs β (paper eq. 4).
    Spirit,
    /// α fixed at ½ whenever an estimate exists; Σ ignored (paper's vanilla-VF).
    VanillaVf,
}

/// One run's settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScenarioConfig {
    /// Which scenario.
    pub scenario: Scenario,
    /// SPIRIT or vanilla-VF.
    pub variant: Variant,
    /// Longest run (ns); the run also ends when all four tasks are done.
    pub duration_ns: i64,
    /// Seed of the operator's tremor, the sensor noise and random schedules.
    pub seed: u64,
    /// Depth sensor rate (Hz, 10–30).
    pub sensor_hz: f64,
    /// Communication delay T (ns).
    pub delay_ns: i64,
    /// The failures.
    pub schedule: FailureSchedule,
    /// Lockstep only: cloud capture → estimate at the authority, on the sim clock (ns).
    pub perception_latency_ns: i64,
}

impl ScenarioConfig {
    /// The default settings of `scenario`: nominal has no failures; failures alternates noise
    /// bursts and a dead sensor (1.5 s every 6 s from 4 s, the dead sensor every fourth);
    /// set2 fails perception from a seeded onset to the end, with the user study's fixture
    /// disturbance.
    pub fn new(scenario: Scenario, duration_ns: i64, seed: u64) -> Self {
        let schedule = match scenario {
            Scenario::Nominal => FailureSchedule::none(),
            Scenario::Failures => {
                let mut s = FailureSchedule::periodic(
                    4_000_000_000,
                    6_000_000_000,
                    1_500_000_000,
                    // A run without an end (a node process) still gets a finite schedule: a day.
                    duration_ns.min(86_400_000_000_000) - 2_000_000_000,
                    FailureKind::NoiseBurst,
                );
                for (i, w) in s.windows.iter_mut().enumerate() {
                    if i % 4 == 3 {
                        w.kind = FailureKind::DeadSensor;
                    }
                }
                s
            }
            Scenario::Set2 => FailureSchedule {
                windows: vec![FailureWindow {
                    // Onset 2–9 s into the run (by seed), then failed until the end, as the
                    // study perturbed perception for the rest of the trial.
                    onset_ns: 2_000_000_000 + (seed % 8) as i64 * 1_000_000_000,
                    duration_ns,
                    kind: FailureKind::NoiseBurst,
                }],
                fixture: Some(FixtureDisturbance::USER_STUDY),
                ..FailureSchedule::default()
            },
        };
        Self {
            scenario,
            variant: Variant::Spirit,
            duration_ns,
            seed,
            sensor_hz: 10.0,
            delay_ns: 0,
            schedule,
            perception_latency_ns: 30_000_000,
        }
    }

    /// Sensor period (ns).
    pub fn sensor_period_ns(&self) -> i64 {
        (1e9 / self.sensor_hz.clamp(1.0, 100.0)) as i64
    }
}
