//! spirit console: the operator's and supervisor's view of a running system (paper Fig. 6,
//! §III-C) — egui/eframe on wgpu, also rendering offscreen for CI.
//!
//! - [`render`]: our own wgpu point/line/mesh renderer for the 3D view; knows nothing of the app.
//! - [`model`]: everything the console knows, fed by decoded messages; no GUI, no I/O.
//! - [`source`]: where messages come from — a live zenoh link, an embedded demo, a replay.
//! - [`cue`]: the audible cue on every authority change (`audio` feature).
//! - [`pedal`]: the pedal override input (keyboard key, Linux evdev, a fake for tests).
//! - [`ui`]: panels and the 3D view's scene building; UI code sends [`command::Command`]s.
//! - [`command`]: the commands panels send and the views of app state they read.
//! - [`app`]: the console application (state, commands, eframe glue).
//! - [`headless`]: offscreen frames to PNG without a window.
//! - [`pacing`]: the frame pacer that keeps the console within its CPU budget.
//! - [`os`]: the console's CPU clock and scheduling priority.
//! - [`synthetic`]: deterministic sessions for tests, benchmarks and screenshots.

pub mod app;
pub mod command;
pub mod cue;
pub mod headless;
pub mod model;
pub mod os;
pub mod pacing;
pub mod pedal;
pub mod render;
pub mod source;
pub mod synthetic;
pub mod ui;
