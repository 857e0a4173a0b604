//! [`GuidanceSwitches`]: how often guidance switched on and off, as the operator feels it —
//! switches per minute and flicker (a switch less than a second after the previous one), counted
//! from the authority events. The same definitions as the demo summary's (`eval::Monitor`).

use std::collections::{BTreeMap, VecDeque};

use spirit_core::authority::ALPHA_TELEOP;
use spirit_core::eval::FLICKER_WINDOW_NS;

/// Switches kept for the per-minute rate (ns).
const MINUTE_NS: i64 = 60_000_000_000;

/// Guidance switches seen on `authority/events`.
#[derive(Debug, Clone, Default)]
pub struct GuidanceSwitches {
    on: Option<bool>,
    last_ns: Option<i64>,
    recent_ns: VecDeque<i64>,
    /// Switches since the console started.
    pub total: u64,
    /// Of those, flicker: less than a second after the previous switch.
    pub flicker: u64,
    /// Stamp of the latest flicker (ns).
    pub last_flicker_ns: Option<i64>,
    /// Flicker by the cause of the switch off it belongs to.
    pub flicker_by_cause: BTreeMap<FlickerCause, u64>,
    /// Stamp of the latest flicker that is a fault of the system rather than perception
    /// honestly reporting (see [`FlickerCause::is_fault`]) (ns).
    pub last_fault_flicker_ns: Option<i64>,
    last_off_cause: Option<FlickerCause>,
    /// Switches off because the estimate was stale (perception overran the staleness limit, or
    /// the sensor died).
    pub stale_failsafes: u64,
}

impl GuidanceSwitches {
    /// An authority event at `stamp_ns` toward `new_alpha` (1: off; below 1: on) for `reason`
    /// (the wire's machine-readable kind). Events that do not change whether guidance is on (a
    /// repeated state) are not switches.
    pub fn event(&mut self, stamp_ns: i64, new_alpha: f64, reason: &str) {
        let on = new_alpha < ALPHA_TELEOP;
        if self.on == Some(on) {
            return;
        }
        if !on && reason == "stale_estimate" {
            self.stale_failsafes += 1;
        }
        let first = self.on.is_none();
        self.on = Some(on);
        if !on {
            self.last_off_cause = Some(FlickerCause::of_reason(reason));
        }
        if first && !on {
            // The first event that says "off" is where the console started listening.
            return;
        }
        self.total += 1;
        if self
            .last_ns
            .is_some_and(|t| stamp_ns.saturating_sub(t) < FLICKER_WINDOW_NS)
        {
            self.flicker += 1;
            self.last_flicker_ns = Some(stamp_ns);
            let cause = self.last_off_cause.unwrap_or(FlickerCause::Other);
            *self.flicker_by_cause.entry(cause).or_insert(0) += 1;
            if cause.is_fault() {
                self.last_fault_flicker_ns = Some(stamp_ns);
            }
        }
        self.last_ns = Some(stamp_ns);
        self.recent_ns.push_back(stamp_ns);
        while self
            .recent_ns
            .front()
            .is_some_and(|&t| t <= stamp_ns - MINUTE_NS)
        {
            self.recent_ns.pop_front();
        }
    }

    /// Switches in the minute before `now_ns`.
    pub fn last_minute(&self, now_ns: i64) -> usize {
        self.recent_ns
            .iter()
            .filter(|&&t| t > now_ns - MINUTE_NS && t <= now_ns)
            .count()
    }
}

/// Why guidance went off before it came back (or went off again) within a second: what the
/// console can tell from the wire's reason alone (it does not know the simulator's truth, so
/// an injected failure is filed under the reason it produced).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FlickerCause {
    /// Σ above β, or a covariance that is not one: the uncertainty doing its job.
    Uncertainty,
    /// Registration failed outright.
    PerceptionError,
    /// The task mode changed (an estimate of the old mode, none yet, or no mode).
    TaskMode,
    /// The operator's pedal.
    Pedal,
    /// The estimate was stale or future-stamped: perception overran its deadline, the sensor
    /// or the link stalled, or a clock stepped.
    Timing,
    /// Anything else (haptic lost, fixture invalid, a reason this console does not know).
    Other,
}

impl FlickerCause {
    /// The cause of a switch off for the wire's reason kind.
    pub fn of_reason(reason: &str) -> Self {
        match reason {
            "above_threshold" | "non_finite_covariance" | "not_positive_definite" => {
                Self::Uncertainty
            }
            "perception_error" => Self::PerceptionError,
            "mode_mismatch" | "unknown_mode" | "no_estimate" => Self::TaskMode,
            "pedal_forced_teleop" | "pedal_forced_assist" => Self::Pedal,
            "stale_estimate" | "future_estimate" | "sensor_silent" => Self::Timing,
            _ => Self::Other,
        }
    }

    /// Flicker the system itself caused (late or lost inputs): shown as an alarm. Flicker from
    /// uncertainty, a failed registration, a task change or the pedal is the rule answering a
    /// real change, counted and shown, not raised.
    pub fn is_fault(self) -> bool {
        matches!(self, Self::Timing | Self::Other)
    }

    /// Short label for the link panel.
    pub fn label(self) -> &'static str {
        match self {
            Self::Uncertainty => "Σ above β",
            Self::PerceptionError => "registration failed",
            Self::TaskMode => "task change",
            Self::Pedal => "pedal",
            Self::Timing => "stale input",
            Self::Other => "other",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn switches_per_minute_and_flicker() {
        let mut g = GuidanceSwitches::default();
        g.event(0, 1.0, "no_estimate"); // where the console started: not a switch
        g.event(2 * S, 0.5, "below_threshold"); // on
        g.event(2 * S + S / 2, 0.5, "below_threshold"); // repeated: not a switch
        g.event(10 * S, 1.0, "above_threshold"); // off, 8 s later: not flicker
        g.event(10 * S + 300_000_000, 0.5, "below_threshold"); // on again 0.3 s later: flicker
        g.event(10 * S + 600_000_000, 1.0, "stale_estimate"); // and off: flicker
        assert_eq!(g.total, 4);
        assert_eq!(g.stale_failsafes, 1);
        assert_eq!(g.flicker, 2);
        assert_eq!(g.last_minute(11 * S), 4);
        // The minute before 70.2 s holds the switches at 10.3 s and 10.6 s.
        assert_eq!(g.last_minute(70 * S + 200_000_000), 2);
        assert_eq!(g.last_minute(70 * S + S / 2), 1);
        assert_eq!(g.last_flicker_ns, Some(10 * S + 600_000_000));
        // The first flicker belongs to the switch off above β, the second to the stale one:
        // only that one is a fault.
        assert_eq!(g.flicker_by_cause.get(&FlickerCause::Uncertainty), Some(&1));
        assert_eq!(g.flicker_by_cause.get(&FlickerCause::Timing), Some(&1));
        assert_eq!(g.last_fault_flicker_ns, Some(10 * S + 600_000_000));
    }

    #[test]
    fn flicker_after_a_task_change_is_counted_but_not_a_fault() {
        let mut g = GuidanceSwitches::default();
        g.event(0, 1.0, "no_estimate");
        g.event(S, 0.5, "below_threshold");
        g.event(5 * S, 1.0, "mode_mismatch");
        g.event(5 * S + 400_000_000, 0.5, "below_threshold");
        assert_eq!(g.flicker, 1);
        assert_eq!(g.flicker_by_cause.get(&FlickerCause::TaskMode), Some(&1));
        assert_eq!(g.last_fault_flicker_ns, None);
        assert_eq!(FlickerCause::of_reason("haptic_lost"), FlickerCause::Other);
        assert!(FlickerCause::of_reason("future_estimate").is_fault());
    }
}
