//! Panels and the 3D view's scene building. Panels read the model and push [`Command`]s; the
//! app applies them (STYLE: UI code sends commands instead of mutating app state).
//!
//! [`Command`]: crate::command::Command

pub mod authority_panel;
pub mod events_panel;
pub mod fleet_strip;
pub mod link_panel;
pub mod plots;
pub mod recording_panel;
pub mod theme;
pub mod timeline;
pub mod view3d;

use crate::model::EventKind;
use crate::render::{CameraPreset, OrbitCamera};

/// How cloud points are coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ColorMode {
    /// By height (world z).
    Height,
    /// By source: sensor, registered, twin partition.
    Source,
    /// Registered points by distance to the twin partition (0–5 cm).
    Residual,
}

impl ColorMode {
    /// All, in menu order.
    pub const ALL: [Self; 3] = [Self::Height, Self::Source, Self::Residual];

    /// Label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Height => "height",
            Self::Source => "source",
            Self::Residual => "residual",
        }
    }
}

/// What the user chose to see (persisted between runs).
// Independent view toggles, each a checkbox: a bitflag type would only obscure them.
#[allow(clippy::struct_excessive_bools)]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewSettings {
    /// Cloud colouring.
    pub color_mode: ColorMode,
    /// k of the k-σ covariance glyphs.
    pub sigma_k: f64,
    /// The 3D camera.
    pub camera: OrbitCamera,
    /// Point sprite radius (logical pixels).
    pub point_radius: f32,
    /// Show the sensor cloud placed by kinematics.
    pub show_sensor: bool,
    /// Show the registered cloud.
    pub show_aligned: bool,
    /// Show the active mode's twin partition.
    pub show_partition: bool,
    /// Show the twin meshes.
    pub show_twin: bool,
    /// Plots frozen.
    pub plots_paused: bool,
    /// Event kinds shown.
    pub event_kinds: Vec<EventKind>,
    /// Event text filter.
    pub event_filter: String,
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self {
            color_mode: ColorMode::Source,
            sigma_k: 2.0,
            camera: OrbitCamera::preset(
                CameraPreset::Robot,
                nalgebra::Point3::new(0.0, 0.0, 1.2),
                None,
            ),
            point_radius: 1.5,
            show_sensor: true,
            show_aligned: true,
            show_partition: true,
            show_twin: true,
            plots_paused: false,
            event_kinds: EventKind::ALL.to_vec(),
            event_filter: String::new(),
        }
    }
}

/// The k-σ glyph sizes the control offers.
pub const SIGMA_K_RANGE: std::ops::RangeInclusive<f64> = 1.0..=3.0;
/// Point sprite radii a restored setting may have (logical pixels).
pub const POINT_RADIUS_RANGE: std::ops::RangeInclusive<f32> = 0.5..=8.0;
/// The longest event filter kept (characters).
pub const MAX_EVENT_FILTER_CHARS: usize = 256;

impl ViewSettings {
    /// These settings with every value brought into what the controls can produce. Persisted
    /// settings come from a file the console does not own (another version, a hand edit, a
    /// broken disk): a NaN camera distance or a 10⁶-pixel point sprite would leave the 3D view
    /// blank or fill it. A non-finite value takes the default, a finite one is clamped; the
    /// returned names say what changed, for the log.
    #[must_use]
    pub fn sanitized(mut self) -> (Self, Vec<&'static str>) {
        let defaults = Self::default();
        let (camera, mut changed) = self.camera.sanitized(&defaults.camera);
        self.camera = camera;
        let k = if self.sigma_k.is_finite() {
            self.sigma_k
                .clamp(*SIGMA_K_RANGE.start(), *SIGMA_K_RANGE.end())
        } else {
            defaults.sigma_k
        };
        if k.to_bits() != self.sigma_k.to_bits() {
            self.sigma_k = k;
            changed.push("k-σ");
        }
        let r = if self.point_radius.is_finite() {
            self.point_radius
                .clamp(*POINT_RADIUS_RANGE.start(), *POINT_RADIUS_RANGE.end())
        } else {
            defaults.point_radius
        };
        if r.to_bits() != self.point_radius.to_bits() {
            self.point_radius = r;
            changed.push("point radius");
        }
        if self.event_filter.chars().count() > MAX_EVENT_FILTER_CHARS {
            self.event_filter = self
                .event_filter
                .chars()
                .take(MAX_EVENT_FILTER_CHARS)
                .collect();
            changed.push("event filter");
        }
        let mut kinds = Vec::new();
        for k in &self.event_kinds {
            if !kinds.contains(k) {
                kinds.push(*k);
            }
        }
        if kinds.len() != self.event_kinds.len() {
            self.event_kinds = kinds;
            changed.push("event kinds");
        }
        (self, changed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A persisted file with impossible values restores a usable view and says what it fixed;
    /// sane settings pass unchanged.
    #[test]
    fn restored_settings_are_brought_into_range() {
        let good = ViewSettings::default();
        assert_eq!(good.clone().sanitized(), (good.clone(), vec![]));
        let mut bad = good.clone();
        bad.camera.distance_m = f64::NAN;
        bad.camera.fov_y_rad = 0.0;
        bad.camera.target_in_world.x = 1e300;
        bad.sigma_k = -4.0;
        bad.point_radius = 1e6;
        bad.event_filter = "x".repeat(10_000);
        bad.event_kinds = vec![EventKind::ALL[0]; 3];
        let (fixed, changed) = bad.sanitized();
        // Exact values: a default copied or a bound clamped to, bit for bit.
        assert_eq!(
            fixed.camera.distance_m.to_bits(),
            good.camera.distance_m.to_bits()
        );
        assert_eq!(fixed.camera.target_in_world.x.to_bits(), 1.0e4f64.to_bits());
        assert!((fixed.camera.fov_y_rad - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!(fixed.sigma_k.to_bits(), 1.0f64.to_bits());
        assert_eq!(fixed.point_radius.to_bits(), 8.0f32.to_bits());
        assert_eq!(fixed.event_filter.len(), MAX_EVENT_FILTER_CHARS);
        assert_eq!(fixed.event_kinds, vec![EventKind::ALL[0]]);
        assert_eq!(
            changed,
            vec![
                "target x",
                "distance",
                "field of view",
                "k-σ",
                "point radius",
                "event filter",
                "event kinds"
            ]
        );
    }
}
