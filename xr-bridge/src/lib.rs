//! `spirit-xr-bridge`: streams spirit's scene and telemetry to HoloLens 2 / WebXR clients over
//! HTTPS + WebSocket, and optionally to Foxglove viewers (issue #6).
//!
//! Layers, each using only those above it: [`protocol`] (the versioned binary protocol: bytes
//! only), [`view_decimation`] (which points a headset gets first; pure), [`scene`] (zenoh samples → the messages clients get; pure), [`hub`] (the zenoh side:
//! a read-only subscriber feeding latest-wins channels), [`session`] (one client: flow control,
//! degradation), [`server`] (TLS, token, HTTP routes, the WebXR page), [`tls`] and [`token`]
//! (files on first run).

pub mod client;
pub mod foxglove_endpoint;
pub mod foxglove_gate;
pub mod hub;
pub mod protocol;
pub mod scene;
pub mod server;
pub mod session;
pub mod synthetic;
pub mod tls;
pub mod token;
pub mod view_decimation;
