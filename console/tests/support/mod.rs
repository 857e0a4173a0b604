//! Shared test setup: the twin (ray-cast once per test binary), synthetic models, one wgpu
//! device per binary, and the only place snapshot thresholds are chosen.

#![allow(dead_code)] // each test binary uses part of it

use std::sync::{Arc, Mutex, OnceLock};

use eframe::egui_wgpu::{self, RenderState};
use egui_kittest::{Harness, SnapshotOptions};
use spirit_console::app::{Clock, ConsoleApp, Feed};
use spirit_console::model::{ConsoleModel, TwinView};
use spirit_console::pedal::{KeyPedal, PedalController};
use spirit_console::source::Role;
use spirit_console::synthetic::SyntheticSession;
use spirit_core::authority::PedalConfig;
use spirit_core::msg::RawSample;

/// The mock-up twin, built once.
pub fn twin() -> Arc<TwinView> {
    static TWIN: OnceLock<Arc<TwinView>> = OnceLock::new();
    Arc::clone(TWIN.get_or_init(|| Arc::new(TwinView::mockup().expect("mock-up twin"))))
}

/// A session's messages.
pub fn messages(session: &SyntheticSession) -> Vec<RawSample> {
    session.messages(&twin()).expect("synthetic session")
}

/// A model fed with `samples`.
pub fn model_of(samples: &[RawSample]) -> ConsoleModel {
    let mut m = ConsoleModel::new("demo", twin());
    for s in samples {
        m.ingest(s);
    }
    m
}

/// A console over a filled model, its clock at the newest message.
pub fn app_of(model: ConsoleModel, feed: Feed, role: Role) -> ConsoleApp {
    let now = model.latest_ns.unwrap_or(0);
    let pedal = (role == Role::Operator && !matches!(feed, Feed::Replay(_))).then(|| {
        PedalController::new(
            Box::new(KeyPedal::new(eframe::egui::Key::Space)),
            PedalConfig {
                debounce_ns: 0,
                ..PedalConfig::default()
            },
        )
    });
    ConsoleApp::new(
        Arc::new(Mutex::new(model)),
        feed,
        role,
        pedal,
        PedalConfig::default(),
    )
    .with_clock(Clock::Fixed(now))
}

/// One device for the whole test binary (STYLE: a shared wgpu device); each harness gets its own
/// egui renderer and 3D renderer on it.
fn shared_state() -> RenderState {
    static STATE: OnceLock<RenderState> = OnceLock::new();
    STATE
        .get_or_init(|| {
            let state = spirit_console::headless::render_state(
                spirit_console::headless::AdapterPreference::Cpu,
            )
            .expect("a wgpu adapter (mesa-vulkan-drivers gives lavapipe)");
            let info = state.adapter.get_info();
            if std::env::var_os("CI").is_some() {
                assert_eq!(
                    info.device_type,
                    egui_wgpu::wgpu::DeviceType::Cpu,
                    "CI snapshots must come from a software rasteriser, got {info:?}"
                );
            }
            state
        })
        .clone()
}

fn fresh_state() -> RenderState {
    let mut state = shared_state();
    state.renderer = Arc::new(eframe::egui::mutex::RwLock::new(egui_wgpu::Renderer::new(
        &state.device,
        state.target_format,
        egui_wgpu::RendererOptions {
            predictable_texture_filtering: true,
            ..egui_wgpu::RendererOptions::default()
        },
    )));
    spirit_console::render::install(&state);
    state
}

/// A harness drawing `app` (logic + ui every frame) at `size` logical pixels.
pub fn harness(app: ConsoleApp, size: [f32; 2]) -> Harness<'static, ConsoleApp> {
    Harness::builder()
        .with_size(size)
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(
            fresh_state(),
        ))
        .build_ui_state(
            |ui, app: &mut ConsoleApp| {
                app.logic(ui.ctx());
                app.show(ui);
            },
            app,
        )
}

/// A harness for any UI closure.
pub fn harness_ui(
    size: [f32; 2],
    ui: impl FnMut(&mut eframe::egui::Ui) + 'static,
) -> Harness<'static> {
    Harness::builder()
        .with_size(size)
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(
            fresh_state(),
        ))
        .build_ui(ui)
}

/// Pure UI (no 3D view): not one pixel may differ (a one-character label change moves ~6).
pub fn ui_snapshot(h: &mut Harness<'_, impl Sized>, name: &str) {
    h.snapshot_options(name, &SnapshotOptions::new().max_failed_pixels(0));
}

/// Views with the 3D renderer: point sprites and 1-px lines rasterise with sub-pixel rounding
/// that differs between Mesa's Vulkan and GL software paths; 0.05 % of a 1280×720 frame
/// (460 pixels) allows that and still fails on a moved glyph, a changed colour or a missing cloud.
pub fn view_snapshot(h: &mut Harness<'_, impl Sized>, name: &str) {
    h.snapshot_options(name, &SnapshotOptions::new().max_failed_pixels(460));
}
