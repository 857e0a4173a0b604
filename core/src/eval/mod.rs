//! Scoring and calibration (DESIGN §1 layer 7): what the system is measured by, computed from
//! plain data. Pure: scenes and ticks in, figures out; the CLI and the runners print them.
//!
//! - [`registration`], [`ablation`]: registration methods on the twin (the paper's ablation
//!   protocol, §V-A).
//! - [`run`]: [`Monitor`] watches every control tick of a demo run and makes its
//!   [`DemoSummary`] (tasks, false switches, detection, flicker, latencies).
//! - [`beta`]: β per mode for any [`crate::perception::PoseEstimator`] on nominal views
//!   ([`calibrate_beta`], the demo's `assets/authority/beta.json`); [`learned_beta`]: β of a
//!   learned expert and of its ICP-refined estimate on its dataset's validation split.

pub mod ablation;
pub mod beta;
pub mod learned_beta;
pub mod registration;
pub mod run;

pub use beta::{BetaCalibration, CalibrationParams, ModeCalibration, calibrate_beta};
pub use run::{
    DemoSummary, Detection, FLICKER_WINDOW_NS, FalseSwitch, Monitor, PerceptionFigures, Quantiles,
    RecordingStats, RunFigures, TaskOutcome, dead_sensor_bound_ms,
};
