//! The simulator, pure (issue #3, DESIGN §1 layer 4): what `spirit sim` and the embedded
//! demo step at 1 kHz. No clocks, no threads: every step takes `dt_secs` or a time stamp.
//!
//! - [`DelayLine`]: the communication delay T of paper eq. 2, `s̄_r(t) = s_h(t − T)`.
//! - [`FloatingBase`]: the cable-suspended platform, a damped spring that sways under the arm's
//!   reaction and a tunable disturbance (the appendix's floating-base plots).
//! - [`EndEffector`]: the arm's tool frame as a rigid body driven by the commanded wrench.
//! - [`ScriptedOperator`]: a haptic-device operator that tracks a goal with reaction delay,
//!   bounded speed and seeded hand tremor, so the loop runs unattended.
//!
//! - [`TaskSequence`]: the four tasks in scenario order with goals and success criteria.
//!
//! - [`RobotSnapshot`], [`HapticSnapshot`]: what the robot and the haptic device report.
//!
//! The models the demo steps, built from those parts:
//! - [`RobotSim`], [`SensorSim`]: the aerial manipulator with its task sequence, and its depth
//!   sensor rendering the twin; [`HapticSim`]: the haptic device with the scripted operator.
//! - [`FailureSchedule`]: when perception is made to fail (noise bursts, a dead sensor) and the
//!   user study's fixture disturbance; [`Scenario`], [`ScenarioConfig`]: what a demo run does.

mod delay;
mod end_effector;
mod failure;
mod floating_base;
mod haptic;
mod operator;
mod robot;
mod scenario;
mod snapshot;
mod task;

pub use delay::DelayLine;
pub use end_effector::{EndEffector, EndEffectorParams};
pub use failure::{
    FailureKind, FailureSchedule, FailureWindow, FixtureDisturbance, NoiseParams, add_noise,
};
pub use floating_base::{FloatingBase, FloatingBaseParams};
pub use haptic::HapticSim;
pub use operator::{OperatorParams, ScriptedOperator};
pub use robot::{RobotParams, RobotSim, SensorSim, key_views, start_pose};
pub use scenario::{Scenario, ScenarioConfig, Variant};
pub use snapshot::{HapticSnapshot, RobotSnapshot};
pub use task::{
    TaskResult, TaskSequence, TaskTolerances, cage_handle_pose, fixture_target, twin_goal,
    valve_knob_pose,
};

#[cfg(test)]
mod tests;
