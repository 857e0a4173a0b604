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
    /// The input's failure, if it failed (the pedal then requests nothing and says so).
    pub error: Option<String>,
}

/// Input + debouncing + hold/toggle. Publishing is the caller's (only an operator publishes).
pub struct PedalController {
    input: Box<dyn PedalInput>,
    pedal: Pedal,
    error: Option<String>,
    last_published: Option<(PedalRequest, i64)>,
}

/// Re-publish the current request this often (ns) even without a change: the authority node
/// lets a force-assist request lapse after 1 s without news (runtime/control.rs).
pub const REPUBLISH_NS: i64 = 200_000_000;

impl PedalController {
    /// Reads `input` with `config`.
    pub fn new(input: Box<dyn PedalInput>, config: PedalConfig) -> Self {
        Self {
            input,
            pedal: Pedal::new(config),
            error: None,
            last_published: None,
        }
    }

    /// The same input with new settings (hold ↔ toggle); the request starts released.
    #[must_use]
    pub fn with_config(self, config: PedalConfig) -> Self {
        Self::new(self.input, config)
    }

    /// Feeds the focused window's keyboard state.
    pub fn keyboard(&mut self, key_down: &dyn Fn(eframe::egui::Key) -> bool) {
        self.input.keyboard(key_down);
    }

    /// Samples the input at `now_ns`; returns a request to publish when it changed or is due for
    /// a refresh.
    pub fn update(&mut self, now_ns: i64) -> Option<(PedalRequest, bool)> {
        match self.input.level(now_ns) {
            Ok(level) => {
                self.pedal.sample(level, now_ns);
            }
            Err(e) => {
                if self.error.as_ref() != Some(&e) {
                    tracing::error!("pedal input {}: {e}", self.input.describe());
                }
                self.error = Some(e);
                // A failed input is released, never stuck pressed.
                self.pedal.sample(false, now_ns);
            }
        }
        self.pedal.advance(now_ns);
        let request = self.pedal.request();
        let due = self
            .last_published
            .is_none_or(|(r, t)| r != request || now_ns - t >= REPUBLISH_NS);
        due.then(|| {
            self.last_published = Some((request, now_ns));
            (request, self.pedal.is_pressed())
        })
    }

    /// The state to show.
    pub fn status(&self) -> PedalStatus {
        PedalStatus {
            pressed: self.pedal.is_pressed(),
            request: self.pedal.request(),
            input: self.input.describe(),
            error: self.error.clone(),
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
        assert_eq!(s.error.as_deref(), Some("device unplugged"));
    }
}
