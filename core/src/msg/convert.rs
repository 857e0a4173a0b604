//! Domain ↔ wire conversions. Outgoing conversions cannot fail; incoming ones validate and name
//! the offending field. Non-finite *covariances* pass through on purpose: the authority must see
//! them to fall back to teleoperation with the right reason. Non-finite poses and wrenches are
//! rejected here: nothing downstream could use them safely.

use nalgebra::{Isometry3, Matrix6, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::{MsgError, v1};
use crate::authority::{
    AuthorityEvent, Decision, EstimateInput, GuidancePhase, PedalRequest, Reason, Source, Twist6,
};
use crate::sim::{HapticSnapshot, RobotSnapshot};
use crate::task_mode::TaskMode;

/// ns since the epoch → protobuf `Timestamp`.
pub fn timestamp(ns: i64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: ns.div_euclid(1_000_000_000),
        nanos: ns.rem_euclid(1_000_000_000) as i32,
    }
}

/// protobuf `Timestamp` → ns since the epoch.
pub fn stamp_ns(
    t: Option<&prost_types::Timestamp>,
    message: &'static str,
) -> Result<i64, MsgError> {
    let t = t.ok_or(MsgError::Missing {
        message,
        field: "timestamp",
    })?;
    if !(0..1_000_000_000).contains(&t.nanos) {
        return Err(MsgError::Invalid {
            message,
            field: "timestamp",
            problem: format!("nanos {} outside [0, 1e9)", t.nanos),
        });
    }
    if !(0..=MAX_STAMP_SECONDS).contains(&t.seconds) {
        return Err(MsgError::Invalid {
            message,
            field: "timestamp",
            problem: format!(
                "{} s since the epoch is outside the plausible range [0, {MAX_STAMP_SECONDS}] \
                 (1970–2100)",
                t.seconds
            ),
        });
    }
    // In range, so neither can overflow; checked all the same.
    t.seconds
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(i64::from(t.nanos)))
        .ok_or(MsgError::Invalid {
            message,
            field: "timestamp",
            problem: format!("{} s overflows i64 nanoseconds", t.seconds),
        })
}

/// The latest plausible stamp, 2100-01-01T00:00:00Z (s since the epoch). Stamps are bounded on
/// entry so that every age computed from them (`now − stamp`) stays far from i64's range; a
/// stamp before the epoch or after 2100 is a broken clock or a hostile message.
pub const MAX_STAMP_SECONDS: i64 = 4_102_444_800;

/// Domain → wire task mode.
pub fn task_mode_to_wire(mode: TaskMode) -> v1::TaskMode {
    match mode {
        TaskMode::GraspValve => v1::TaskMode::GraspValve,
        TaskMode::TurnValve => v1::TaskMode::TurnValve,
        TaskMode::PickCage => v1::TaskMode::PickCage,
        TaskMode::PlaceCage => v1::TaskMode::PlaceCage,
    }
}

/// Wire → domain task mode; unspecified or unknown values are errors.
pub fn task_mode_from_wire(value: i32, message: &'static str) -> Result<TaskMode, MsgError> {
    match v1::TaskMode::try_from(value) {
        Ok(v1::TaskMode::GraspValve) => Ok(TaskMode::GraspValve),
        Ok(v1::TaskMode::TurnValve) => Ok(TaskMode::TurnValve),
        Ok(v1::TaskMode::PickCage) => Ok(TaskMode::PickCage),
        Ok(v1::TaskMode::PlaceCage) => Ok(TaskMode::PlaceCage),
        Ok(v1::TaskMode::Unspecified) | Err(_) => Err(MsgError::Invalid {
            message,
            field: "mode",
            problem: format!("{value} is not a task mode"),
        }),
    }
}

fn vector(v: &Vector3<f64>) -> v1::Vector3 {
    v1::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn vector_from(
    v: Option<&v1::Vector3>,
    message: &'static str,
    field: &'static str,
) -> Result<Vector3<f64>, MsgError> {
    let v = v.ok_or(MsgError::Missing { message, field })?;
    let out = Vector3::new(v.x, v.y, v.z);
    if !out.iter().all(|c| c.is_finite()) {
        return Err(MsgError::Invalid {
            message,
            field,
            problem: format!("non-finite {out:?}"),
        });
    }
    Ok(out)
}

/// `Isometry3` → wire pose.
pub fn pose_to_wire(pose: &Isometry3<f64>) -> v1::Pose {
    let q = pose.rotation.quaternion();
    v1::Pose {
        position: Some(vector(&pose.translation.vector)),
        orientation: Some(v1::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

/// Wire pose → `Isometry3`: finite, and the quaternion's norm within 1e-3 of 1 (then normalised).
pub fn pose_from_wire(
    pose: Option<&v1::Pose>,
    message: &'static str,
    field: &'static str,
) -> Result<Isometry3<f64>, MsgError> {
    let p = pose.ok_or(MsgError::Missing { message, field })?;
    let t = vector_from(p.position.as_ref(), message, field)?;
    let q = p
        .orientation
        .as_ref()
        .ok_or(MsgError::Missing { message, field })?;
    let q = Quaternion::new(q.w, q.x, q.y, q.z);
    let n = q.norm();
    if !(n.is_finite() && (n - 1.0).abs() < 1e-3) {
        return Err(MsgError::Invalid {
            message,
            field,
            problem: format!("orientation quaternion has norm {n}"),
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Everything an estimate message carries, in domain types.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateFields<'a> {
    /// Acquisition time of the source cloud (ns).
    pub stamp_ns: i64,
    /// Frame of the pose (the partition frame).
    pub frame_id: &'a str,
    /// Expert.
    pub mode: TaskMode,
    /// The estimate.
    pub target_from_sensor: Isometry3<f64>,
    /// Σ, DESIGN §2 coordinates.
    pub covariance: Matrix6<f64>,
    /// Method label.
    pub method: &'a str,
    /// Cloud stamp → publication (ns).
    pub latency_ns: u64,
    /// Set when perception flags the estimate invalid.
    pub error: Option<&'a str>,
}

/// Domain → wire estimate (covariance row-major).
pub fn estimate_to_wire(e: &EstimateFields<'_>) -> v1::Estimate {
    v1::Estimate {
        timestamp: Some(timestamp(e.stamp_ns)),
        frame_id: e.frame_id.to_string(),
        mode: task_mode_to_wire(e.mode) as i32,
        target_from_sensor: Some(pose_to_wire(&e.target_from_sensor)),
        covariance: (0..36).map(|i| e.covariance[(i / 6, i % 6)]).collect(),
        method: e.method.to_string(),
        latency_ns: e.latency_ns,
        error: e.error.unwrap_or_default().to_string(),
    }
}

/// A perception estimate as every receiver keeps it — the authority node, the console, the XR
/// bridge: the one estimate type past the wire (issue #16; it had five names).
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedEstimate {
    /// Stamp, mode, Σ and perception's error flag: what the authority rule reads.
    pub input: EstimateInput,
    /// `partition_from_sensor` (`target_from_sensor` on the wire); the identity when a flagged
    /// estimate carried no usable pose.
    pub partition_from_sensor: Isometry3<f64>,
    /// Method label (`ransac+icp`, `rt+gp`, …).
    pub method: String,
    /// Cloud stamp → estimate published (ns), as perception reported it.
    pub latency_ns: u64,
}

impl ReceivedEstimate {
    /// Cloud stamp → estimate published (ms).
    pub fn latency_ms(&self) -> f64 {
        self.latency_ns as f64 * 1e-6
    }
}

/// Wire → [`ReceivedEstimate`]. Structural problems (missing fields, a covariance that is not 36
/// numbers, an unknown mode) are errors; a NaN or indefinite covariance is passed on for the
/// authority to reject with its reason.
pub fn estimate_from_wire(m: &v1::Estimate) -> Result<ReceivedEstimate, MsgError> {
    const MSG: &str = "spirit.v1.Estimate";
    let stamp_ns = stamp_ns(m.timestamp.as_ref(), MSG)?;
    let mode = task_mode_from_wire(m.mode, MSG)?;
    if m.covariance.len() != 36 {
        return Err(MsgError::Invalid {
            message: MSG,
            field: "covariance",
            problem: format!("{} values, expected 36", m.covariance.len()),
        });
    }
    let covariance = Matrix6::from_row_slice(&m.covariance);
    let pose = pose_from_wire(m.target_from_sensor.as_ref(), MSG, "target_from_sensor");
    let (pose, perception_error) = match (pose, m.error.is_empty()) {
        (Ok(p), true) => (p, None),
        (Ok(p), false) => (p, Some(m.error.clone())),
        // A flagged estimate may carry no usable pose; keep the flag.
        (Err(_), false) => (Isometry3::identity(), Some(m.error.clone())),
        (Err(e), true) => return Err(e),
    };
    Ok(ReceivedEstimate {
        input: EstimateInput {
            stamp_ns,
            mode,
            covariance,
            perception_error,
        },
        partition_from_sensor: pose,
        method: m.method.clone(),
        latency_ns: m.latency_ns,
    })
}

fn source_to_wire(s: Source) -> v1::AuthoritySource {
    match s {
        Source::Uncertainty => v1::AuthoritySource::Uncertainty,
        Source::Pedal => v1::AuthoritySource::Pedal,
        Source::Failsafe => v1::AuthoritySource::Failsafe,
    }
}

/// A reason's machine-readable kind and its human-readable detail.
pub fn reason_text(r: &Reason) -> (&'static str, String) {
    match r {
        Reason::NoEstimate => ("no_estimate", "no estimate received yet".into()),
        Reason::StaleEstimate { age_ns } => (
            "stale_estimate",
            format!("estimate is {:.0} ms old", *age_ns as f64 / 1e6),
        ),
        Reason::SensorSilent {
            silent_ns,
            period_ns,
        } => (
            "sensor_silent",
            format!(
                "no sensor frame for {:.0} ms (one every {:.0} ms expected)",
                *silent_ns as f64 / 1e6,
                *period_ns as f64 / 1e6
            ),
        ),
        Reason::FutureEstimate { ahead_ns } => (
            "future_estimate",
            format!(
                "estimate is stamped {:.0} ms in the future",
                *ahead_ns as f64 / 1e6
            ),
        ),
        Reason::UnknownMode => ("unknown_mode", "task mode unknown".into()),
        Reason::ModeMismatch { estimate, task } => (
            "mode_mismatch",
            format!("estimate from {estimate}, task is {task}"),
        ),
        Reason::NonFiniteCovariance => (
            "non_finite_covariance",
            "covariance has NaN or infinite entries".into(),
        ),
        Reason::NotPositiveDefinite => (
            "not_positive_definite",
            "covariance is not positive definite".into(),
        ),
        Reason::PerceptionError { message } => ("perception_error", message.clone()),
        Reason::AboveThreshold { metric, beta } => (
            "above_threshold",
            format!("‖Σ‖ = {metric:.3e} > β = {beta:.3e}"),
        ),
        Reason::Dwelling {
            metric,
            beta,
            trusted_ns,
            estimates,
        } => (
            "dwelling",
            format!(
                "‖Σ‖ = {metric:.3e} ≤ β = {beta:.3e}; trusted for {:.0} ms, {estimates} estimate{}: guidance returns after the dwell",
                *trusted_ns as f64 / 1e6,
                if *estimates == 1 { "" } else { "s" }
            ),
        ),
        Reason::BelowThreshold { metric, beta } => (
            "below_threshold",
            format!("‖Σ‖ = {metric:.3e} ≤ β = {beta:.3e}"),
        ),
        Reason::HapticLost => (
            "haptic_lost",
            "no fresh haptic state: robot braked, the fixture may not drive it alone".into(),
        ),
        Reason::FixtureInvalid => (
            "fixture_invalid",
            "the virtual fixture's wrench is not finite: dropped, the operator's kept".into(),
        ),
        Reason::PedalForcedTeleop => (
            "pedal_forced_teleop",
            "operator forced teleoperation".into(),
        ),
        Reason::PedalForcedAssist => ("pedal_forced_assist", "operator forced assistance".into()),
    }
}

/// A tick's decision → `AuthorityState`.
pub fn authority_state_to_wire(
    now_ns: i64,
    d: &Decision,
    mode: Option<TaskMode>,
) -> v1::AuthorityState {
    let (reason, reason_detail) = reason_text(&d.reason);
    v1::AuthorityState {
        timestamp: Some(timestamp(now_ns)),
        frame_id: String::new(),
        alpha: d.alpha,
        source: source_to_wire(d.source) as i32,
        reason: reason.to_string(),
        reason_detail,
        metric: d.metric.unwrap_or(f64::NAN),
        beta: d.beta.unwrap_or(f64::NAN),
        mode: mode.map_or(v1::TaskMode::Unspecified, task_mode_to_wire) as i32,
        refused: d
            .refused
            .as_ref()
            .map(|r| reason_text(r).1)
            .unwrap_or_default(),
        guidance: guidance_phase_to_wire(d.phase) as i32,
    }
}

/// The guidance phase → wire.
pub fn guidance_phase_to_wire(p: GuidancePhase) -> v1::GuidancePhase {
    match p {
        GuidancePhase::Off => v1::GuidancePhase::Off,
        GuidancePhase::Dwelling => v1::GuidancePhase::Dwelling,
        GuidancePhase::Ramping => v1::GuidancePhase::Ramping,
        GuidancePhase::On => v1::GuidancePhase::On,
    }
}

/// The wire's guidance phase; `None` when unset (an older publisher) or unknown.
pub fn guidance_phase_from_wire(p: i32) -> Option<GuidancePhase> {
    match v1::GuidancePhase::try_from(p).ok()? {
        v1::GuidancePhase::Off => Some(GuidancePhase::Off),
        v1::GuidancePhase::Dwelling => Some(GuidancePhase::Dwelling),
        v1::GuidancePhase::Ramping => Some(GuidancePhase::Ramping),
        v1::GuidancePhase::On => Some(GuidancePhase::On),
        v1::GuidancePhase::Unspecified => None,
    }
}

/// An authority event → wire.
pub fn authority_event_to_wire(e: &AuthorityEvent) -> v1::AuthorityEvent {
    let (reason, reason_detail) = reason_text(&e.reason);
    v1::AuthorityEvent {
        timestamp: Some(timestamp(e.stamp_ns)),
        frame_id: String::new(),
        old_alpha: e.old_alpha,
        new_alpha: e.new_alpha,
        source: source_to_wire(e.source) as i32,
        reason: reason.to_string(),
        reason_detail,
        refusal: e.refusal,
    }
}

/// A wrench → wire.
pub fn wrench_to_wire(stamp_ns: i64, frame_id: &str, w: &Twist6) -> v1::Wrench {
    v1::Wrench {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: frame_id.to_string(),
        force: Some(v1::Vector3 {
            x: w[0],
            y: w[1],
            z: w[2],
        }),
        torque: Some(v1::Vector3 {
            x: w[3],
            y: w[4],
            z: w[5],
        }),
    }
}

/// Wire → wrench (stamp and value); non-finite components are rejected.
pub fn wrench_from_wire(m: &v1::Wrench) -> Result<(i64, Twist6), MsgError> {
    const MSG: &str = "spirit.v1.Wrench";
    let stamp = stamp_ns(m.timestamp.as_ref(), MSG)?;
    let f = vector_from(m.force.as_ref(), MSG, "force")?;
    let t = vector_from(m.torque.as_ref(), MSG, "torque")?;
    Ok((stamp, Twist6::new(f.x, f.y, f.z, t.x, t.y, t.z)))
}

/// A pedal request → wire.
pub fn pedal_to_wire(stamp_ns: i64, request: PedalRequest, pressed: bool) -> v1::Pedal {
    let request = match request {
        PedalRequest::None => v1::PedalRequest::None,
        PedalRequest::ForceTeleop => v1::PedalRequest::ForceTeleop,
        PedalRequest::ForceAssist => v1::PedalRequest::ForceAssist,
    };
    v1::Pedal {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: String::new(),
        request: request as i32,
        pressed,
    }
}

/// Wire → pedal request (stamp, request). An unknown request value is an error; the caller
/// treats it as no override (the safe reading of a garbled pedal is "no forced assistance").
pub fn pedal_from_wire(m: &v1::Pedal) -> Result<(i64, PedalRequest), MsgError> {
    const MSG: &str = "spirit.v1.Pedal";
    let stamp = stamp_ns(m.timestamp.as_ref(), MSG)?;
    let request = match v1::PedalRequest::try_from(m.request) {
        Ok(v1::PedalRequest::None) => PedalRequest::None,
        Ok(v1::PedalRequest::ForceTeleop) => PedalRequest::ForceTeleop,
        Ok(v1::PedalRequest::ForceAssist) => PedalRequest::ForceAssist,
        Err(_) => {
            return Err(MsgError::Invalid {
                message: MSG,
                field: "request",
                problem: format!("{} is not a pedal request", m.request),
            });
        }
    };
    Ok((stamp, request))
}

fn twist_to_wire(t: &Twist6) -> (v1::Vector3, v1::Vector3) {
    (
        vector(&t.fixed_rows::<3>(0).into_owned()),
        vector(&t.fixed_rows::<3>(3).into_owned()),
    )
}

fn twist_from_wire(
    linear: Option<&v1::Vector3>,
    angular: Option<&v1::Vector3>,
    message: &'static str,
) -> Result<Twist6, MsgError> {
    let v = vector_from(linear, message, "linear_velocity")?;
    let w = vector_from(angular, message, "angular_velocity")?;
    Ok(Twist6::new(v.x, v.y, v.z, w.x, w.y, w.z))
}

/// A robot snapshot → `RobotState` (frame "world").
pub fn robot_state_to_wire(r: &RobotSnapshot) -> v1::RobotState {
    let (linear, angular) = twist_to_wire(&r.twist);
    v1::RobotState {
        timestamp: Some(timestamp(r.stamp_ns)),
        frame_id: "world".into(),
        world_from_tool: Some(pose_to_wire(&r.world_from_tool)),
        linear_velocity: Some(linear),
        angular_velocity: Some(angular),
        base_offset: Some(vector(&r.base_offset_m)),
        mode: r.mode.map_or(v1::TaskMode::Unspecified, task_mode_to_wire) as i32,
        valve_angle: r.valve_angle_rad,
        holding: r.holding,
        world_from_sensor: Some(pose_to_wire(&r.world_from_sensor)),
        task_goal: r.task_goal.as_ref().map(pose_to_wire),
    }
}

/// Wire → robot snapshot. Poses and velocities must be finite; an unspecified mode means the
/// scenario is complete; an unknown one is an error.
pub fn robot_state_from_wire(m: &v1::RobotState) -> Result<RobotSnapshot, MsgError> {
    const MSG: &str = "spirit.v1.RobotState";
    let mode = if m.mode == v1::TaskMode::Unspecified as i32 {
        None
    } else {
        Some(task_mode_from_wire(m.mode, MSG)?)
    };
    if !m.valve_angle.is_finite() {
        return Err(MsgError::Invalid {
            message: MSG,
            field: "valve_angle",
            problem: format!("non-finite {}", m.valve_angle),
        });
    }
    Ok(RobotSnapshot {
        stamp_ns: stamp_ns(m.timestamp.as_ref(), MSG)?,
        world_from_tool: pose_from_wire(m.world_from_tool.as_ref(), MSG, "world_from_tool")?,
        twist: twist_from_wire(m.linear_velocity.as_ref(), m.angular_velocity.as_ref(), MSG)?,
        base_offset_m: vector_from(m.base_offset.as_ref(), MSG, "base_offset")?,
        mode,
        valve_angle_rad: m.valve_angle,
        holding: m.holding,
        world_from_sensor: pose_from_wire(m.world_from_sensor.as_ref(), MSG, "world_from_sensor")?,
        task_goal: m
            .task_goal
            .as_ref()
            .map(|g| pose_from_wire(Some(g), MSG, "task_goal"))
            .transpose()?,
    })
}

/// A haptic snapshot → `HapticState` (frame "world").
pub fn haptic_state_to_wire(h: &HapticSnapshot) -> v1::HapticState {
    let (linear, angular) = twist_to_wire(&h.twist);
    v1::HapticState {
        timestamp: Some(timestamp(h.stamp_ns)),
        frame_id: "world".into(),
        world_from_hand: Some(pose_to_wire(&h.world_from_hand)),
        linear_velocity: Some(linear),
        angular_velocity: Some(angular),
    }
}

/// Wire → haptic snapshot; NaN poses or velocities (a faulty device) are rejected here, so the
/// control loop sees a missing device, never a NaN command.
pub fn haptic_state_from_wire(m: &v1::HapticState) -> Result<HapticSnapshot, MsgError> {
    const MSG: &str = "spirit.v1.HapticState";
    Ok(HapticSnapshot {
        stamp_ns: stamp_ns(m.timestamp.as_ref(), MSG)?,
        world_from_hand: pose_from_wire(m.world_from_hand.as_ref(), MSG, "world_from_hand")?,
        twist: twist_from_wire(m.linear_velocity.as_ref(), m.angular_velocity.as_ref(), MSG)?,
    })
}
