//! The simulator's pure parts (issue #3, DESIGN §1 layer 4): what `spirit sim` and the embedded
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

mod delay;
mod end_effector;
mod floating_base;
mod operator;
mod snapshot;
mod task;

pub use delay::DelayLine;
pub use end_effector::{EndEffector, EndEffectorParams};
pub use floating_base::{FloatingBase, FloatingBaseParams};
pub use operator::{OperatorParams, ScriptedOperator};
pub use snapshot::{HapticSnapshot, RobotSnapshot};
pub use task::{
    TaskResult, TaskSequence, TaskTolerances, cage_handle_pose, fixture_target, twin_goal,
    valve_knob_pose,
};

#[cfg(test)]
mod tests;
