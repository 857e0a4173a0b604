//! Panels and the 3D view's scene building. Panels read the model and push [`Command`]s; the
//! app applies them (STYLE: UI code sends commands instead of mutating app state).
//!
//! [`Command`]: crate::app::Command

pub mod authority_panel;
pub mod events_panel;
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
