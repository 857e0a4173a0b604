//! Every colour the console uses, in one place (gamma-space RGBA8). Authority states differ in
//! colour *and* shape (a round badge for assist, a square one for teleop) so α never rests on
//! colour alone.

use eframe::egui::Color32;

/// Guidance on (α = ½).
pub const ASSIST: Color32 = Color32::from_rgb(46, 160, 90);
/// Guidance off (α = 1).
pub const TELEOP: Color32 = Color32::from_rgb(230, 120, 20);
/// A problem the operator must see.
pub const ALARM: Color32 = Color32::from_rgb(215, 50, 50);
/// Muted text.
pub const MUTED: Color32 = Color32::from_rgb(140, 140, 140);
/// Healthy link.
pub const OK: Color32 = Color32::from_rgb(70, 170, 90);

/// 3D view background.
pub const VIEW_BACKGROUND: [u8; 4] = [24, 26, 30, 255];
/// Ground grid.
pub const GRID: [u8; 4] = [60, 64, 72, 255];
/// Twin meshes.
pub const TWIN_MESH: [u8; 4] = [120, 124, 132, 255];
/// Sensor cloud (source colour mode).
pub const SENSOR_CLOUD: [u8; 4] = [210, 210, 210, 255];
/// Registered cloud (source colour mode).
pub const ALIGNED_CLOUD: [u8; 4] = [70, 190, 255, 255];
/// The active mode's twin partition `Q_m`.
pub const PARTITION: [u8; 4] = [90, 200, 120, 255];
/// Axis colours x, y, z.
pub const AXES: [[u8; 4]; 3] = [[230, 70, 70, 255], [80, 200, 80, 255], [80, 120, 240, 255]];
/// Floating base marker.
pub const BASE: [u8; 4] = [200, 160, 240, 255];

/// `[u8; 4]` of an egui colour.
pub fn rgba(c: Color32) -> [u8; 4] {
    c.to_array()
}

/// A perceptual-ish ramp (blue → cyan → green → yellow → red) at `t` ∈ [0, 1].
pub fn ramp(t: f64) -> [u8; 4] {
    const STOPS: [[f64; 3]; 5] = [
        [40.0, 60.0, 200.0],
        [40.0, 190.0, 220.0],
        [70.0, 200.0, 90.0],
        [240.0, 210.0, 60.0],
        [220.0, 50.0, 40.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let c = |k: usize| (STOPS[i][k] * (1.0 - f) + STOPS[i + 1][k] * f).round() as u8;
    [c(0), c(1), c(2), 255]
}

/// Text for egui's default fonts, which lack a few symbols core's messages use (‖, →, ≤, ≥).
pub fn displayable(text: &str) -> String {
    text.replace('‖', "|")
        .replace('→', "->")
        .replace('≤', "<=")
        .replace('≥', ">=")
}
