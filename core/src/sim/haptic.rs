//! [`HapticSim`]: the haptic device with a scripted operator on it, so the loop runs unattended.

use nalgebra::Isometry3;

use crate::authority::Twist6;
use crate::sim::{HapticSnapshot, OperatorParams, ScriptedOperator};

/// The device: the operator's hand pose `s_h` and the force fed back to it.
#[derive(Debug, Clone)]
pub struct HapticSim {
    operator: ScriptedOperator,
    feedback: Twist6,
    now_ns: i64,
}

impl HapticSim {
    /// The hand starts where the tool is (the device is indexed to the robot at start).
    pub fn new(params: OperatorParams, world_from_tool: Isometry3<f64>, now_ns: i64) -> Self {
        Self {
            operator: ScriptedOperator::new(params, world_from_tool),
            feedback: Twist6::zeros(),
            now_ns,
        }
    }

    /// Advances by `dt_secs` to `now_ns`, the operator looking at `goal` (the task's goal as shown
    /// in the console/XR; `None` once the scenario is done: the hand stays put).
    pub fn step(&mut self, now_ns: i64, goal: Option<&Isometry3<f64>>, dt_secs: f64) {
        self.now_ns = now_ns;
        let goal = goal.copied().unwrap_or(self.operator.world_from_hand);
        self.operator.step(now_ns, &goal, dt_secs);
    }

    /// Force feedback from the authority node (`[F; τ]`, world axes); non-finite values are
    /// ignored (the device would render nothing rather than a NaN force).
    pub fn feedback(&mut self, wrench: Twist6) {
        if wrench.iter().all(|v| v.is_finite()) {
            self.feedback = wrench;
        }
    }

    /// The force the operator feels now.
    pub fn felt_force(&self) -> Twist6 {
        self.feedback
    }

    /// The device state to publish.
    pub fn snapshot(&self) -> HapticSnapshot {
        HapticSnapshot {
            stamp_ns: self.now_ns,
            world_from_hand: self.operator.world_from_hand,
            twist: self.operator.twist,
        }
    }
}
