//! Authority allocation (paper eq. 1–4, DESIGN §3.3): who commands the robot, and the wrench
//! that results. Pure logic: time comes in as `now_ns`, nothing here blocks or does I/O.
//!
//! - [`Authority`]: the per-tick state machine deciding α ∈ [½, 1] from the uncertainty, the
//!   fail-safe rules and the pedal — at once toward 1; toward ½ after a dwell and a ramp under
//!   the default [`AuthorityRule::Smooth`], at once under the paper's rule — emitting an
//!   [`AuthorityEvent`] on every switch.
//! - [`FrameCadence`]: the dead-sensor watchdog, a frame overdue by one learned period plus a
//!   tolerance.
//! - [`Pedal`]: debounced hold/toggle interpretation of the foot pedal.
//! - [`blend_wrench`]: `F = α F_h + (1 − α) F_a` with the impedance laws of eqs. 2–3 and
//!   saturation.
//!
//! Any doubt resolves toward safety: α = 1 (teleoperation, guidance off), with the reason.

mod cadence;
mod decide;
mod pedal;
mod wrench;

pub use cadence::{DEFAULT_FRAME_TOLERANCE_NS, FrameCadence, Silence};
pub use decide::{
    ALPHA_ASSIST, ALPHA_TELEOP, Authority, AuthorityConfig, AuthorityEvent, AuthorityInput,
    AuthorityRule, Decision, EstimateInput, GuidancePhase, MAX_DWELL_OR_RAMP_NS, Reason,
    SmoothGuidance, Source, UncertaintyMetric,
};
pub use pedal::{Pedal, PedalConfig, PedalMode, PedalRequest};
pub use wrench::{ImpedanceGains, Twist6, WrenchLimits, blend_wrench, impedance_wrench, saturate};

#[cfg(test)]
mod tests;
