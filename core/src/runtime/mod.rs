//! The running system (DESIGN §1 layer 8): the nodes' logic — simulated robot and sensor, haptic
//! device with a scripted operator, perception, the authority loop — and the runners that wire
//! them: [`run_lockstep`] in one thread on a sim clock, and the zenoh demo (every node its own
//! session on loopback, wall clock).
//!
//! Each node is a plain struct stepped with explicit times (`RobotSim::step`,
//! `ControlLoop::tick`, …); the runners own clocks, threads and transport.

mod calibrate;
mod control;
mod failure;
mod haptic;
mod live;
mod lockstep;
mod nodes;
mod perceive;
mod perception_source;
mod recorder_node;
mod replay;
mod robot;
mod rule_args;
mod scenario;
mod setup;
mod workers;

pub use calibrate::{BetaCalibration, CalibrationParams, ModeCalibration, calibrate_beta};
pub use control::{ControlInputs, ControlLoop, ControlOutput, ControlParams, StampRefused};
pub use failure::{
    FailureKind, FailureSchedule, FailureWindow, FixtureDisturbance, NoiseParams, add_noise,
};
pub use haptic::HapticSim;
pub use live::{DEMO_ROBOT, LiveOptions, free_loopback_port, run_zenoh};
pub use lockstep::{TICK_NS, run_lockstep};
pub use nodes::{
    AuthorityFigures, AuthorityHooks, Counted, Counters, FrameTruth, Histogram, LoopContext,
    authority_loop, haptic_loop, lateness_probe, perceive_loop, realtime_priority, sensor_loop,
    sim_loop, status_line,
};
pub use perceive::{
    ClassicalEstimator, PerceptionOutput, PerceptionSetupError, PoseEstimator, PoseWithCovariance,
    perceive,
};
pub use perception_source::{
    DEFAULT_BETA_PATH, PerceptionSource, PerceptionSourceError, load_beta,
};
pub use recorder_node::{RECORDER_QUEUE, RecorderNode, RecorderNodeError, RecordingStats};
pub use replay::{MAX_REPLAY_GAP_SECS, REPLAY_SPEED_RANGE, ReplayOptions, ReplayStats, replay};
pub use robot::{RobotParams, RobotSim, SensorSim, key_views, start_pose};
pub use rule_args::{AuthorityRuleArgs, RuleName};
pub use scenario::{
    DemoSummary, Detection, FLICKER_WINDOW_NS, FalseSwitch, Monitor, PerceptionFigures, Quantiles,
    RunFigures, Scenario, ScenarioConfig, TaskOutcome, Variant,
};
pub use setup::{DEMO_VOXEL_M, DemoSetup, RunNodes};
pub use workers::{perception_workers, sensor_workers};

#[cfg(test)]
mod tests;
