//! [`AuthorityRuleArgs`]: the flags that choose how guidance returns (DESIGN §3.3), shared by
//! `spirit demo`, `spirit authority` and `spirit-console --demo`.

use crate::authority::{AuthorityRule, MAX_DWELL_OR_RAMP_NS, SmoothGuidance};

/// Which return-of-guidance rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum RuleName {
    /// Dwell, then ramp α from 1 to ½ (no flicker; beyond the paper).
    #[default]
    Smooth,
    /// The paper's memoryless eq. 4: α = ½ on the first trusted tick.
    Paper,
}

/// The authority rule's flags, flattened into a command's arguments.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct AuthorityRuleArgs {
    /// How guidance comes back after it went off: `smooth` (dwell, then ramp) or `paper`
    /// (memoryless). Guidance always goes off at once.
    #[cfg_attr(feature = "clap", arg(long, value_enum, default_value_t = RuleName::Smooth))]
    pub authority_rule: RuleName,
    /// Smooth rule: the least time (ms) the estimate must be trusted continuously before
    /// guidance returns.
    #[cfg_attr(
        feature = "clap",
        arg(long, default_value_t = 250.0, value_name = "MS")
    )]
    pub dwell_ms: f64,
    /// Smooth rule: distinct fresh estimates that must be trusted in a row before guidance
    /// returns (the first counts).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 2, value_name = "N"))]
    pub dwell_estimates: u32,
    /// Smooth rule: time (ms) over which α ramps from 1 to ½ once the dwell is over (0: a step).
    #[cfg_attr(
        feature = "clap",
        arg(long, default_value_t = 200.0, value_name = "MS")
    )]
    pub ramp_ms: f64,
    /// The dead-sensor watchdog: a sensor frame this much (ms) later than one learned period
    /// is a fail-safe (`sensor_silent`); `off` leaves only the staleness limit.
    #[cfg_attr(
        feature = "clap",
        arg(long, default_value = "20", value_name = "MS|off")
    )]
    pub frame_tolerance_ms: String,
}

impl Default for AuthorityRuleArgs {
    fn default() -> Self {
        Self {
            authority_rule: RuleName::Smooth,
            dwell_ms: 250.0,
            dwell_estimates: 2,
            ramp_ms: 200.0,
            frame_tolerance_ms: "20".into(),
        }
    }
}

impl AuthorityRuleArgs {
    /// The watchdog's tolerance (ns), `None` for `off`, or an error naming the flag.
    pub fn frame_tolerance_ns(&self) -> Result<Option<i64>, String> {
        let text = self.frame_tolerance_ms.trim();
        if text == "off" {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() && (0.0..=1000.0).contains(&v) => {
                Ok(Some((v * 1e6).round() as i64))
            }
            _ => Err(format!(
                "--frame-tolerance-ms must be a number of milliseconds in 0–1000 or `off`, got {text:?}"
            )),
        }
    }

    /// The rule, or an error naming the flag that is out of range.
    pub fn rule(&self) -> Result<AuthorityRule, String> {
        let max_ms = MAX_DWELL_OR_RAMP_NS as f64 * 1e-6;
        let ms = |flag: &str, v: f64| {
            if v.is_finite() && (0.0..=max_ms).contains(&v) {
                Ok((v * 1e6).round() as i64)
            } else {
                Err(format!(
                    "--{flag} must be a number of milliseconds in 0–{max_ms:.0}, got {v}"
                ))
            }
        };
        let dwell_ns = ms("dwell-ms", self.dwell_ms)?;
        let ramp_ns = ms("ramp-ms", self.ramp_ms)?;
        if !(1..=1000).contains(&self.dwell_estimates) {
            return Err(format!(
                "--dwell-estimates must lie in 1–1000, got {}",
                self.dwell_estimates
            ));
        }
        Ok(match self.authority_rule {
            RuleName::Paper => AuthorityRule::Paper,
            RuleName::Smooth => AuthorityRule::Smooth(SmoothGuidance {
                dwell_estimates: self.dwell_estimates,
                dwell_ns,
                ramp_ns,
            }),
        })
    }
}
