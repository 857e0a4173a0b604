//! The authority node's state as a viewer shows it: read from the wire once, with the one check
//! every viewer needs (α finite and in [0, 1]), for the console's panels and the XR bridge's
//! telemetry alike.

use crate::authority::GuidancePhase;
use crate::msg::convert::{guidance_phase_from_wire, stamp_ns, task_mode_from_wire};
use crate::msg::{MsgError, v1};
use crate::task_mode::TaskMode;

/// Where α comes from, as shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceView {
    /// tr Σ against β.
    Uncertainty,
    /// The operator's pedal.
    Pedal,
    /// A fail-safe rule.
    Failsafe,
    /// Not set on the wire.
    Unknown,
}

impl SourceView {
    /// From the wire's `AuthoritySource`.
    pub fn from_wire(source: i32) -> Self {
        match v1::AuthoritySource::try_from(source) {
            Ok(v1::AuthoritySource::Uncertainty) => Self::Uncertainty,
            Ok(v1::AuthoritySource::Pedal) => Self::Pedal,
            Ok(v1::AuthoritySource::Failsafe) => Self::Failsafe,
            _ => Self::Unknown,
        }
    }

    /// Label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Uncertainty => "uncertainty",
            Self::Pedal => "pedal",
            Self::Failsafe => "fail-safe",
            Self::Unknown => "unknown",
        }
    }
}

/// The authority node's latest state.
#[derive(Debug, Clone, PartialEq)]
pub struct AuthorityView {
    /// Stamp (ns).
    pub stamp_ns: i64,
    /// α (½ assist, 1 teleop).
    pub alpha: f64,
    /// Its source.
    pub source: SourceView,
    /// Machine-readable reason.
    pub reason: String,
    /// Human-readable reason.
    pub reason_detail: String,
    /// ‖Σ‖ (NaN without a valid estimate).
    pub metric: f64,
    /// β of the mode (NaN when unknown).
    pub beta: f64,
    /// Active task mode.
    pub mode: Option<TaskMode>,
    /// Non-empty: a force-assist request is being refused, and why.
    pub refused: String,
    /// Where guidance is on its way back (`None` from a publisher older than the field).
    pub phase: Option<GuidancePhase>,
}

impl AuthorityView {
    /// From the wire; α must be finite and in [0, 1].
    pub fn from_wire(m: &v1::AuthorityState) -> Result<Self, MsgError> {
        const MSG: &str = "spirit.v1.AuthorityState";
        if !(m.alpha.is_finite() && (0.0..=1.0).contains(&m.alpha)) {
            return Err(MsgError::Invalid {
                message: MSG,
                field: "alpha",
                problem: format!("{} is not in [0, 1]", m.alpha),
            });
        }
        let source = SourceView::from_wire(m.source);
        Ok(Self {
            stamp_ns: stamp_ns(m.timestamp.as_ref(), MSG)?,
            alpha: m.alpha,
            source,
            reason: m.reason.clone(),
            reason_detail: m.reason_detail.clone(),
            metric: m.metric,
            beta: m.beta,
            mode: task_mode_from_wire(m.mode, MSG).ok(),
            refused: m.refused.clone(),
            phase: guidance_phase_from_wire(m.guidance),
        })
    }

    /// Whether guidance is off (α = 1).
    pub fn is_teleop(&self) -> bool {
        self.alpha >= 1.0
    }
}
