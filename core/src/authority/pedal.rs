//! [`Pedal`]: turning raw foot-switch edges into an operator request.

/// What the operator asks for with the pedal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PedalRequest {
    /// No override: the uncertainty rule decides.
    None,
    /// Force teleoperation (α = 1): always honoured.
    ForceTeleop,
    /// Force assistance (α = ½): honoured only with a fresh, finite estimate.
    ForceAssist,
}

/// How presses map to requests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PedalMode {
    /// The request lasts while the pedal is held.
    Hold,
    /// Each press switches the request on or off.
    Toggle,
}

/// Pedal settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PedalConfig {
    /// Hold or toggle.
    pub mode: PedalMode,
    /// What the pedal requests while engaged (teleop by default: the safe override).
    pub engaged: PedalRequest,
    /// A level must be stable this long (ns) to count; shorter bounces are ignored.
    pub debounce_ns: i64,
}

impl Default for PedalConfig {
    fn default() -> Self {
        Self {
            mode: PedalMode::Hold,
            engaged: PedalRequest::ForceTeleop,
            debounce_ns: 20_000_000,
        }
    }
}

/// Debounced pedal: feed raw levels with [`Pedal::sample`], read [`Pedal::request`].
///
/// A level change is accepted once it has held for `debounce_ns`; in toggle mode each accepted
/// press (released → pressed) flips the request. Time must not run backwards; a sample older
/// than the last is ignored (and reported by the return value).
#[derive(Debug, Clone, PartialEq)]
pub struct Pedal {
    config: PedalConfig,
    stable_pressed: bool,
    candidate: Option<(bool, i64)>,
    toggled_on: bool,
    last_ns: Option<i64>,
    /// Set by [`Pedal::input_failed`]: whether teleoperation was requested when it failed.
    failed: Option<bool>,
}

impl Pedal {
    /// A released pedal.
    pub fn new(config: PedalConfig) -> Self {
        Self {
            config,
            stable_pressed: false,
            candidate: None,
            toggled_on: false,
            last_ns: None,
            failed: None,
        }
    }

    /// Feeds the raw level at `now_ns`. Returns `false` if the sample was older than the last
    /// one and therefore ignored.
    pub fn sample(&mut self, pressed: bool, now_ns: i64) -> bool {
        if self.last_ns.is_some_and(|t| now_ns < t) {
            return false;
        }
        self.last_ns = Some(now_ns);
        if self.failed.take().is_some() {
            // The input reads again: its level is what it is, at once (a recovery is not a
            // bounce, and a foot held through the failure must not drop teleoperation for a
            // debounce), and a toggle does not flip.
            self.candidate = None;
            self.stable_pressed = pressed;
            return true;
        }
        if pressed == self.stable_pressed {
            self.candidate = None;
            return true;
        }
        match self.candidate {
            Some((level, since)) if level == pressed => {
                if now_ns - since >= self.config.debounce_ns {
                    self.accept(pressed);
                }
            }
            _ => {
                self.candidate = Some((pressed, now_ns));
                if self.config.debounce_ns <= 0 {
                    self.accept(pressed);
                }
            }
        }
        true
    }

    /// Lets time pass without a new level (a held level becomes accepted once debounced).
    pub fn advance(&mut self, now_ns: i64) {
        if let Some((level, since)) = self.candidate
            && now_ns - since >= self.config.debounce_ns
            && self.last_ns.is_none_or(|t| now_ns >= t)
        {
            self.accept(level);
        }
    }

    fn accept(&mut self, pressed: bool) {
        self.candidate = None;
        if pressed && !self.stable_pressed && self.config.mode == PedalMode::Toggle {
            self.toggled_on = !self.toggled_on;
        }
        self.stable_pressed = pressed;
    }

    /// The input failed at `now_ns` (device gone, read error). Doubt resolves toward α = 1: a
    /// force-assist request ends at once, toggled or held; teleoperation requested when the
    /// input failed stays requested until the input reads again (the operator's foot may be on
    /// it). The next [`Self::sample`] takes the level as read.
    pub fn input_failed(&mut self, now_ns: i64) {
        if self.last_ns.is_none_or(|t| now_ns >= t) {
            self.last_ns = Some(now_ns);
        }
        let teleop = self.request() == PedalRequest::ForceTeleop;
        self.failed = Some(teleop);
        self.candidate = None;
        self.stable_pressed = false;
        if self.config.engaged == PedalRequest::ForceAssist {
            self.toggled_on = false;
        }
    }

    /// The settings.
    pub fn config(&self) -> PedalConfig {
        self.config
    }

    /// True between [`Self::input_failed`] and the next sample.
    pub fn is_failed(&self) -> bool {
        self.failed.is_some()
    }

    /// The debounced level.
    pub fn is_pressed(&self) -> bool {
        self.stable_pressed
    }

    /// The operator's current request.
    pub fn request(&self) -> PedalRequest {
        match self.failed {
            Some(true) => return PedalRequest::ForceTeleop,
            Some(false) => return PedalRequest::None,
            None => {}
        }
        let engaged = match self.config.mode {
            PedalMode::Hold => self.stable_pressed,
            PedalMode::Toggle => self.toggled_on,
        };
        if engaged {
            self.config.engaged
        } else {
            PedalRequest::None
        }
    }
}
