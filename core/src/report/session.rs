//! [`SessionInfo`]: what a recorded session was — the scenario, its seed, when it started and the
//! failure windows injected — written by `spirit demo --record` as an MCAP metadata record
//! (`spirit.session`) so that `spirit report` can time detections against the truth; and
//! [`SessionBounds`] (`spirit.session.bounds`), the detection bounds the run measured, written
//! when it ends. Recordings of real robots have neither: their failures are not known.

use std::collections::BTreeMap;

use crate::sim::{FailureWindow, Scenario, Variant};

/// The metadata record holding [`SessionInfo`].
pub const SESSION_METADATA: &str = "spirit.session";
/// The metadata record holding [`SessionBounds`].
pub const BOUNDS_METADATA: &str = "spirit.session.bounds";

/// A simulated session as its runner knew it when it started.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionInfo {
    /// The robot (`spirit/<robot>/…`).
    pub robot: String,
    /// Wall-clock start (ns since the Unix epoch): failure windows count from it.
    pub start_ns: i64,
    /// The scenario run.
    pub scenario: Scenario,
    /// SPIRIT or vanilla-VF.
    pub variant: Variant,
    /// Its seed.
    pub seed: u64,
    /// The failures injected, from `start_ns`.
    pub failure_windows: Vec<FailureWindow>,
    /// How long after a window's end a switch to teleoperation still counts as its detection
    /// (ns; the demo's monitor: one sensor period + 200 ms).
    pub grace_ns: i64,
}

/// The detection bounds a run measured (ms), known when it ends (`eval::RunFigures`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionBounds {
    /// A noise burst: one sensor period + the slowest perception + one control tick.
    pub noise_burst_ms: f64,
    /// A dead sensor: `eval::dead_sensor_bound_ms`.
    pub dead_sensor_ms: f64,
}

/// Why a session record could not be read. Names the record and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("metadata record {record}: {key}: {problem}")]
pub struct SessionMetadataError {
    /// The record's name.
    pub record: &'static str,
    /// The key.
    pub key: &'static str,
    /// What is wrong.
    pub problem: String,
}

fn field<T: serde::de::DeserializeOwned>(
    map: &BTreeMap<String, String>,
    record: &'static str,
    key: &'static str,
) -> Result<T, SessionMetadataError> {
    let error = |problem: String| SessionMetadataError {
        record,
        key,
        problem,
    };
    let text = map.get(key).ok_or_else(|| error("missing".into()))?;
    serde_json::from_str(text).map_err(|e| error(format!("{text:?}: {e}")))
}

/// A value as JSON text (what every key holds, so one parser reads them all).
fn json(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

impl SessionInfo {
    /// The key/value pairs of the `spirit.session` record (each value JSON).
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("robot".into(), json(&self.robot)),
            ("start_ns".into(), json(&self.start_ns)),
            ("scenario".into(), json(&self.scenario)),
            ("variant".into(), json(&self.variant)),
            ("seed".into(), json(&self.seed)),
            ("failure_windows".into(), json(&self.failure_windows)),
            ("grace_ns".into(), json(&self.grace_ns)),
        ])
    }

    /// Reads a `spirit.session` record; every key is required.
    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, SessionMetadataError> {
        let r = SESSION_METADATA;
        let info = Self {
            robot: field(map, r, "robot")?,
            start_ns: field(map, r, "start_ns")?,
            scenario: field(map, r, "scenario")?,
            variant: field(map, r, "variant")?,
            seed: field(map, r, "seed")?,
            failure_windows: field(map, r, "failure_windows")?,
            grace_ns: field(map, r, "grace_ns")?,
        };
        if let Some(w) = info
            .failure_windows
            .iter()
            .find(|w| w.onset_ns < 0 || w.duration_ns <= 0)
        {
            return Err(SessionMetadataError {
                record: r,
                key: "failure_windows",
                problem: format!(
                    "window at {} ns lasting {} ns: onsets must be ≥ 0 and lengths > 0",
                    w.onset_ns, w.duration_ns
                ),
            });
        }
        Ok(info)
    }
}

impl SessionBounds {
    /// The key/value pairs of the `spirit.session.bounds` record.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("noise_burst_ms".into(), json(&self.noise_burst_ms)),
            ("dead_sensor_ms".into(), json(&self.dead_sensor_ms)),
        ])
    }

    /// Reads a `spirit.session.bounds` record.
    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, SessionMetadataError> {
        let r = BOUNDS_METADATA;
        Ok(Self {
            noise_burst_ms: field(map, r, "noise_burst_ms")?,
            dead_sensor_ms: field(map, r, "dead_sensor_ms")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::FailureKind;

    #[test]
    fn a_session_reads_back_what_was_written_and_bad_values_are_named() {
        let info = SessionInfo {
            robot: "demo".into(),
            start_ns: 1_700_000_000_000_000_000,
            scenario: Scenario::Failures,
            variant: Variant::Spirit,
            seed: 3,
            failure_windows: vec![FailureWindow {
                onset_ns: 4_000_000_000,
                duration_ns: 1_500_000_000,
                kind: FailureKind::DeadSensor,
            }],
            grace_ns: 300_000_000,
        };
        let map = info.to_metadata();
        assert_eq!(SessionInfo::from_metadata(&map), Ok(info));
        let mut missing = map.clone();
        missing.remove("seed");
        let e = SessionInfo::from_metadata(&missing).expect_err("missing seed");
        assert_eq!(
            e.to_string(),
            "metadata record spirit.session: seed: missing"
        );
        let mut bad = map.clone();
        bad.insert(
            "failure_windows".into(),
            r#"[{"onset_ns":-1,"duration_ns":5,"kind":"dead_sensor"}]"#.into(),
        );
        let e = SessionInfo::from_metadata(&bad).expect_err("negative onset");
        assert!(
            e.to_string().contains("failure_windows: window at -1 ns"),
            "{e}"
        );
        let mut garbage = map;
        garbage.insert("start_ns".into(), "soon".into());
        let e = SessionInfo::from_metadata(&garbage).expect_err("garbage");
        assert!(
            e.to_string()
                .starts_with("metadata record spirit.session: start_ns: \"soon\""),
            "{e}"
        );
        let bounds = SessionBounds {
            noise_burst_ms: 216.0,
            dead_sensor_ms: 131.5,
        };
        assert_eq!(
            SessionBounds::from_metadata(&bounds.to_metadata()),
            Ok(bounds)
        );
    }
}
