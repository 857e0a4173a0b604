//! The running system (DESIGN §1 layer 9): the loops, runners and timing, nothing else. The
//! nodes' logic is pure and lives below — the simulated robot, sensor and haptic device in
//! [`crate::sim`], the estimators in [`crate::perception`] and [`crate::learned`], the
//! authority's tick in [`crate::control`], the scoring in [`crate::eval`] — stepped here with
//! explicit times.
//!
//! - [`run_lockstep`]: every node in one thread on a sim clock (bit-identical for a seed).
//! - [`run_zenoh`]: every node its own zenoh session on loopback, wall clock; the loops
//!   ([`sim_loop`], [`sensor_loop`], [`haptic_loop`], [`perceive_loop`], [`authority_loop`]) are
//!   what the node binaries run one each.
//! - [`RecorderNode`], [`replay`]: MCAP from and back onto zenoh; [`Ros2Link`]: spirit's
//!   streams shown to a ROS 2 graph (rmw_zenoh keys) on the same network, and a ROS robot's
//!   topics made spirit's; [`RosRobotPorts`], [`RosSensorPort`]: the simulator as a ROS robot.
//! - [`DemoSetup`], [`PerceptionSource`]: one set-up for every runner; [`Counters`],
//!   [`Histogram`], [`realtime_priority`]: what the loops count and how they keep time.

mod counted;
mod live;
mod lockstep;
mod loops;
mod perceive;
mod perception_source;
mod recorder_node;
mod replay;
mod ros2_link;
mod ros2_robot;
mod rule_args;
mod sched;
mod setup;
mod timing;
mod workers;

pub use crate::ros2::link::Ros2LinkStats;
pub use counted::{Counted, Counters};
pub use live::{DEMO_ROBOT, LiveOptions, demo_node_names, free_loopback_port, run_zenoh};
pub use lockstep::{TICK_NS, run_lockstep};
pub use loops::{
    AuthorityFigures, AuthorityHooks, FrameTruth, LoopContext, authority_loop, haptic_loop,
    perceive_loop, sensor_loop, sim_loop, status_line,
};
pub use perceive::{PerceptionOutput, perceive};
pub use perception_source::{
    DEFAULT_BETA_PATH, DEFAULT_MODELS_PATH, EstimatorChoice, PerceptionSource,
    PerceptionSourceError, load_beta,
};
pub use recorder_node::{RECORDER_QUEUE, RecorderNode, RecorderNodeError};
pub use replay::{MAX_REPLAY_GAP_SECS, REPLAY_SPEED_RANGE, ReplayOptions, ReplayStats, replay};
pub use ros2_link::Ros2Link;
pub use ros2_robot::{RosRobotPorts, RosSensorPort, SIM_BASE_FRAME};
pub use rule_args::{AuthorityRuleArgs, RuleName};
pub use setup::{DEMO_VOXEL_M, DemoSetup, RunNodes};
pub use timing::{
    Histogram, LoopClock, LoopWake, SPIN_US, lateness_probe, loop_clock, realtime_priority,
};
pub use workers::{perception_workers, sensor_workers};

/// Locks `m`, taking the data of a poisoned mutex: a loop that panicked has already ended the
/// run (its thread's error is reported); the others still read consistent plain data.
pub(crate) fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[cfg(test)]
mod tests;
