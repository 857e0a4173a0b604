//! The pedal override (DESIGN §3.3): a raw foot-switch level from some [`PedalInput`], debounced
//! and mapped to a request (hold or toggle) by core's [`Pedal`], published on `cmd/pedal` by the
//! operator console only.
//!
//! USB foot switches usually enumerate as HID keyboards, hence the two real inputs: a key of the
//! focused window ([`KeyPedal`]) and, on Linux, the evdev device read regardless of focus and
//! grabbed so its presses reach no other application ([`EvdevPedal`]). [`ScriptedPedal`] drives
//! tests without hardware.

#[cfg(target_os = "linux")]
mod evdev_input;

#[cfg(target_os = "linux")]
pub use evdev_input::EvdevPedal;

use std::collections::VecDeque;

use spirit_core::authority::{Pedal, PedalConfig, PedalRequest};

/// A raw pedal level source.
pub trait PedalInput: Send {
    /// What it reads, for the UI (`key Space`, `/dev/input/event5 (grabbed)`).
    fn describe(&self) -> String;
    /// The raw level now (pressed = true), or an error that disables the input (shown).
    fn level(&mut self, now_ns: i64) -> Result<bool, String>;
    /// Feeds the focused window's keyboard state (only [`KeyPedal`] uses it).
    fn keyboard(&mut self, _key_down: &dyn Fn(eframe::egui::Key) -> bool) {}
}

/// A key of the focused window.
pub struct KeyPedal {
    key: eframe::egui::Key,
    down: bool,
}

impl KeyPedal {
    /// Reads `key` (only while the console window has focus).
    pub fn new(key: eframe::egui::Key) -> Self {
        Self { key, down: false }
    }
}

impl PedalInput for KeyPedal {
    fn describe(&self) -> String {
        format!("key {} (window focus only)", self.key.name())
    }

    fn level(&mut self, _now_ns: i64) -> Result<bool, String> {
        Ok(self.down)
    }

    fn keyboard(&mut self, key_down: &dyn Fn(eframe::egui::Key) -> bool) {
        self.down = key_down(self.key);
    }
}

/// Levels at given times, for tests: the level of the latest entry at or before `now_ns`.
pub struct ScriptedPedal {
    script: VecDeque<(i64, bool)>,
    level: bool,
}

impl ScriptedPedal {
    /// From `(time ns, level)` pairs in time order.
    pub fn new(script: impl IntoIterator<Item = (i64, bool)>) -> Self {
        Self {
            script: script.into_iter().collect(),
            level: false,
        }
    }
}

impl PedalInput for ScriptedPedal {
    fn describe(&self) -> String {
        "scripted".into()
    }

    fn level(&mut self, now_ns: i64) -> Result<bool, String> {
        while let Some(&(t, l)) = self.script.front() {
            if t > now_ns {
                break;
            }
            self.level = l;
            self.script.pop_front();
        }
        Ok(self.level)
    }
}

/// What the pedal is doing, for the screen and for publishing.
#[derive(Debug, Clone, PartialEq)]
pub struct PedalStatus {
    /// The debounced level.
    pub pressed: bool,
    /// The request it makes.
    pub request: PedalRequest,
    /// The input it reads.
    pub input: String,
    /// An input's failure, if one failed: force-assist then ends, and teleoperation engaged when
    /// it failed holds until it reads again.
    pub error: Option<String>,
}

/// Input + debouncing + hold/toggle. Publishing is the caller's (only an operator publishes).
///
/// One pedal forces teleoperation; an optional second one forces assistance
/// ([`Self::with_assist`]). Teleoperation wins when both are engaged.
pub struct PedalController {
    channels: Vec<Channel>,
    last_published: Option<(PedalRequest, i64)>,
}

/// One foot switch: its input, its debouncer (whose `engaged` says what it requests) and its
/// failure.
struct Channel {
    input: Box<dyn PedalInput>,
    pedal: Pedal,
    error: Option<String>,
}

impl Channel {
    fn new(input: Box<dyn PedalInput>, config: PedalConfig) -> Self {
        Self {
            input,
            pedal: Pedal::new(config),
            error: None,
        }
    }

    fn pedal_config(&self) -> PedalConfig {
        self.pedal.config()
    }

    fn update(&mut self, now_ns: i64) {
        match self.input.level(now_ns) {
            Ok(level) => {
                if self.error.take().is_some() {
                    tracing::info!("pedal input {}: reads again", self.input.describe());
                }
                self.pedal.sample(level, now_ns);
            }
            Err(e) => {
                if self.error.as_ref() != Some(&e) {
                    tracing::error!("pedal input {}: {e}", self.input.describe());
                }
                self.error = Some(e);
                // Force-assist ends at once; teleoperation engaged when it failed holds until
                // the input reads again (core's `Pedal::input_failed`).
                self.pedal.input_failed(now_ns);
            }
        }
        self.pedal.advance(now_ns);
    }
}

/// Re-publish the current request this often (ns) even without a change: the authority node
/// lets a force-assist request lapse after 1 s without news (core/src/control.rs).
pub const REPUBLISH_NS: i64 = 200_000_000;

impl PedalController {
    /// Reads `input` with `config` (what `config.engaged` requests: teleoperation by default).
    pub fn new(input: Box<dyn PedalInput>, config: PedalConfig) -> Self {
        Self {
            channels: vec![Channel::new(input, config)],
            last_published: None,
        }
    }

    /// Adds a second pedal that forces assistance, with the first one's mode and debounce.
    #[must_use]
    pub fn with_assist(mut self, input: Box<dyn PedalInput>) -> Self {
        let config = PedalConfig {
            engaged: PedalRequest::ForceAssist,
            ..self.channels[0].pedal_config()
        };
        self.channels.push(Channel::new(input, config));
        self
    }

    /// The same inputs with a new mode and debounce (hold ↔ toggle); each keeps what it
    /// requests, and every request starts released.
    #[must_use]
    pub fn with_config(self, config: PedalConfig) -> Self {
        Self {
            channels: self
                .channels
                .into_iter()
                .map(|c| {
                    let engaged = c.pedal_config().engaged;
                    Channel::new(c.input, PedalConfig { engaged, ..config })
                })
                .collect(),
            last_published: None,
        }
    }

    /// Feeds the focused window's keyboard state.
    pub fn keyboard(&mut self, key_down: &dyn Fn(eframe::egui::Key) -> bool) {
        for c in &mut self.channels {
            c.input.keyboard(key_down);
        }
    }

    fn request(&self) -> PedalRequest {
        let any = |r| self.channels.iter().any(|c| c.pedal.request() == r);
        if any(PedalRequest::ForceTeleop) {
            PedalRequest::ForceTeleop
        } else if any(PedalRequest::ForceAssist) {
            PedalRequest::ForceAssist
        } else {
            PedalRequest::None
        }
    }

    fn pressed(&self) -> bool {
        self.channels.iter().any(|c| c.pedal.is_pressed())
    }

    /// Samples the inputs at `now_ns`; returns a request to publish when it changed or is due
    /// for a refresh.
    pub fn update(&mut self, now_ns: i64) -> Option<(PedalRequest, bool)> {
        for c in &mut self.channels {
            c.update(now_ns);
        }
        let request = self.request();
        let due = self
            .last_published
            .is_none_or(|(r, t)| r != request || now_ns.saturating_sub(t) >= REPUBLISH_NS);
        due.then(|| {
            self.last_published = Some((request, now_ns));
            (request, self.pressed())
        })
    }

    /// The state to show.
    pub fn status(&self) -> PedalStatus {
        let describe = |c: &Channel| match c.pedal_config().engaged {
            PedalRequest::ForceAssist => format!("assist: {}", c.input.describe()),
            _ => c.input.describe(),
        };
        PedalStatus {
            pressed: self.pressed(),
            request: self.request(),
            input: self
                .channels
                .iter()
                .map(describe)
                .collect::<Vec<_>>()
                .join(" · "),
            error: self
                .channels
                .iter()
                .find_map(|c| c.error.as_ref().map(|e| format!("{}: {e}", describe(c)))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spirit_core::authority::PedalMode;

    const MS: i64 = 1_000_000;

    #[test]
    fn hold_mode_requests_teleop_while_held_after_debounce() {
        let script = ScriptedPedal::new([(10 * MS, true), (12 * MS, false), (20 * MS, true)]);
        let mut c = PedalController::new(Box::new(script), PedalConfig::default());
        let mut requests = Vec::new();
        for t in 0..100 {
            if let Some((r, _)) = c.update(t * MS) {
                requests.push((t, r));
            }
        }
        // The 2 ms bounce at 10 ms is ignored; the press at 20 ms counts after 20 ms debounce.
        assert_eq!(requests[0], (0, PedalRequest::None));
        assert_eq!(requests[1], (40, PedalRequest::ForceTeleop));
        assert!(c.status().pressed);
    }

    #[test]
    fn toggle_mode_flips_on_each_press_and_a_failed_input_releases() {
        struct Failing;
        impl PedalInput for Failing {
            fn describe(&self) -> String {
                "failing".into()
            }
            fn level(&mut self, _: i64) -> Result<bool, String> {
                Err("device unplugged".into())
            }
        }
        let config = PedalConfig {
            mode: PedalMode::Toggle,
            ..PedalConfig::default()
        };
        let script = ScriptedPedal::new([
            (0, true),
            (50 * MS, false),
            (100 * MS, true),
            (150 * MS, false),
        ]);
        let mut c = PedalController::new(Box::new(script), config);
        let mut seen = Vec::new();
        for t in 0..200 {
            if let Some((r, _)) = c.update(t * MS) {
                seen.push(r);
            }
        }
        assert!(seen.contains(&PedalRequest::ForceTeleop));
        assert_eq!(
            c.status().request,
            PedalRequest::None,
            "second press toggles off"
        );
        let mut f = PedalController::new(Box::new(Failing), PedalConfig::default());
        f.update(0);
        let s = f.status();
        assert_eq!(s.request, PedalRequest::None);
        assert_eq!(s.error.as_deref(), Some("failing: device unplugged"));
    }

    /// Pressed until `fail_at`, then failing.
    struct PressedThenFailing {
        fail_at: i64,
    }
    impl PedalInput for PressedThenFailing {
        fn describe(&self) -> String {
            "flaky".into()
        }
        fn level(&mut self, now_ns: i64) -> Result<bool, String> {
            if now_ns < self.fail_at {
                Ok(true)
            } else {
                Err("read error".into())
            }
        }
    }

    #[test]
    fn a_second_pedal_forces_assistance_and_teleop_wins_over_it() {
        let teleop = ScriptedPedal::new([(100 * MS, true), (200 * MS, false)]);
        let assist = ScriptedPedal::new([(0, true), (300 * MS, false)]);
        let config = PedalConfig::default();
        let mut c = PedalController::new(Box::new(teleop), config).with_assist(Box::new(assist));
        let mut at = |t: i64| {
            c.update(t * MS);
            c.status()
        };
        for t in 0..50 {
            at(t);
        }
        assert_eq!(at(50).request, PedalRequest::ForceAssist);
        for t in 51..150 {
            at(t);
        }
        assert_eq!(at(150).request, PedalRequest::ForceTeleop, "teleop wins");
        for t in 151..250 {
            at(t);
        }
        assert_eq!(at(250).request, PedalRequest::ForceAssist);
        for t in 251..350 {
            at(t);
        }
        let s = at(350);
        assert_eq!(s.request, PedalRequest::None);
        assert!(s.input.contains("assist: scripted"), "{}", s.input);
    }

    #[test]
    fn a_toggled_assist_pedal_that_fails_ends_the_request() {
        // Issue #15: in toggle mode a failed input kept the toggled request.
        let config = PedalConfig {
            mode: PedalMode::Toggle,
            ..PedalConfig::default()
        };
        let idle = ScriptedPedal::new([]);
        let mut c = PedalController::new(Box::new(idle), config)
            .with_assist(Box::new(PressedThenFailing { fail_at: 100 * MS }));
        for t in 0..100 {
            c.update(t * MS);
        }
        assert_eq!(c.status().request, PedalRequest::ForceAssist, "toggled on");
        c.update(100 * MS);
        let s = c.status();
        assert_eq!(s.request, PedalRequest::None, "ended by the failure");
        assert_eq!(s.error.as_deref(), Some("assist: flaky: read error"));
        // And a teleop pedal held when it fails keeps teleoperation.
        let mut t = PedalController::new(
            Box::new(PressedThenFailing { fail_at: 100 * MS }),
            PedalConfig::default(),
        );
        for k in 0..=150 {
            t.update(k * MS);
        }
        assert_eq!(t.status().request, PedalRequest::ForceTeleop);
    }
}
