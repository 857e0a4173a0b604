//! Console figures (issue #4): the 3D view's frame rate with many points, the UI's CPU time per
//! frame with all panels and 60 s of 1 kHz data, and peak memory with 1 M points.
//!
//! `cargo bench -p spirit-console --bench console -- [view N…] [ui] [latency] [memory] [--gpu]`
//! (no arguments: all of them, `view 200000 1000000`, on the software rasteriser).

use std::sync::{Arc, Mutex};
use std::time::Instant;

use eframe::egui;
use eframe::egui_wgpu::wgpu;
use spirit_console::app::{Clock, ConsoleApp, Feed};
use spirit_console::headless::{AdapterPreference, render_state};
use spirit_console::model::{ConsoleModel, TwinView};
use spirit_console::render::{
    CameraPreset, OrbitCamera, PointVertex, Renderer3d, SceneDrawData, ViewFrame,
};
use spirit_console::source::Role;
use spirit_console::synthetic::SyntheticSession;
use spirit_core::authority::PedalConfig;

/// A memory line of `/proc/self/status` (`VmHWM`: peak, `VmRSS`: now) in MiB; NaN elsewhere.
fn status_mb(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn peak_rss_mb() -> f64 {
    status_mb("VmHWM:")
}

fn rss_mb() -> f64 {
    status_mb("VmRSS:")
}

/// An operator console over `model` with no live feed (the benchmark fills the model).
fn fixed_app(model: &Arc<Mutex<ConsoleModel>>) -> ConsoleApp {
    ConsoleApp::new(
        Arc::clone(model),
        Feed::Fixed,
        Role::Operator,
        None,
        PedalConfig::default(),
    )
}

/// A cloud of `n` points on a 3 m × 3 m wavy sheet, coloured by height.
fn cloud(n: usize) -> SceneDrawData {
    let side = (n as f64).sqrt().ceil() as usize;
    let mut d = SceneDrawData::default();
    for i in 0..n {
        let (u, v) = (
            (i % side) as f64 / side as f64,
            (i / side) as f64 / side as f64,
        );
        let z = 0.8 + 0.2 * (u * 12.0).sin() * (v * 9.0).cos();
        d.points.push(PointVertex {
            position_in_world: [(u * 3.0 - 1.5) as f32, (v * 3.0 - 1.5) as f32, z as f32],
            color: spirit_console::ui::theme::ramp(z - 0.5),
        });
    }
    d
}

fn view(n: usize, preference: AdapterPreference) -> Result<(), String> {
    let state = render_state(preference)?;
    let info = state.adapter.get_info();
    let path = if std::env::args().any(|a| a == "--instanced") {
        spirit_console::render::PointPath::InstanceBuffer
    } else {
        spirit_console::render::PointPath::for_device(&state.adapter, &state.device)
    };
    let mut renderer = Renderer3d::new(&state.device, state.target_format, path);
    let data = cloud(n);
    let size_px = [1280, 720];
    let empty = SceneDrawData::default();
    let frames = if n >= 1_000_000 { 30 } else { 120 };
    let mut run = |frames: usize, upload_every_frame: bool| {
        // The same camera path for every run: the cost depends on how much of the view the
        // cloud covers.
        let mut camera = OrbitCamera::preset(
            CameraPreset::Robot,
            nalgebra::Point3::new(0.0, 0.0, 0.8),
            None,
        );
        let mut times = Vec::with_capacity(frames);
        for f in 0..frames {
            let t = Instant::now();
            camera.orbit(0.01, 0.0);
            let frame = ViewFrame {
                clip_from_world: camera.clip_from_world(1280.0 / 720.0),
                size_px,
                point_radius_px: 1.5,
            };
            let generation = if upload_every_frame { f as u64 + 10 } else { 1 };
            let mut encoder = state
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
            renderer.render_offscreen(
                &state.device,
                &state.queue,
                &mut encoder,
                1,
                &[(0, &empty), (generation, &data)],
                &frame,
                [0, 0, 0, 255],
            );
            let index = state.queue.submit([encoder.finish()]);
            let _ = state.device.poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            });
            times.push(t.elapsed().as_secs_f64());
        }
        // The median frame: this VM's timing noise is ±20 % from run to run.
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    };
    run(3, false);
    let static_s = run(frames, false);
    let upload_s = run(frames / 2, true);
    println!(
        "view3d {n} points 1280x720 on {} ({:?}, {:?}): {:.1} frames/s camera moving \
         (median frame {:.1} ms); {:.1} frames/s re-uploading the cloud every frame; peak RSS {:.0} MB",
        info.name,
        info.device_type,
        info.backend,
        1.0 / static_s,
        static_s * 1e3,
        1.0 / upload_s,
        peak_rss_mb()
    );
    Ok(())
}

fn ui() -> Result<(), String> {
    let twin = Arc::new(TwinView::mockup()?);
    let session = SyntheticSession {
        duration_s: 60.0,
        failure_s: Some(20.0..25.0),
        ..SyntheticSession::default()
    };
    let t = Instant::now();
    let samples = session.messages(&twin)?;
    let gen_s = t.elapsed().as_secs_f64();
    let mut model = ConsoleModel::new("demo", twin);
    let t = Instant::now();
    for s in &samples {
        model.ingest(s);
    }
    let ingest_us = t.elapsed().as_secs_f64() * 1e6 / samples.len() as f64;
    let now = model.latest_ns.unwrap_or(0);
    let kept = model.plots.alpha.len();
    let mut app = fixed_app(&Arc::new(Mutex::new(model))).with_clock(Clock::Fixed(now));
    let ctx = egui::Context::default();
    let input = || egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(1280.0, 720.0),
        )),
        ..egui::RawInput::default()
    };
    for _ in 0..5 {
        let _ = ctx.run_ui(input(), |ui| {
            app.logic(ui.ctx());
            app.show(ui);
        });
    }
    let mut ui_ms = Vec::new();
    let mut tess_ms = Vec::new();
    for _ in 0..200 {
        let t = Instant::now();
        let out = ctx.run_ui(input(), |ui| {
            app.logic(ui.ctx());
            app.show(ui);
        });
        ui_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let _ = ctx.tessellate(out.shapes, 1.0);
        tess_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let q = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p) as usize]
    };
    println!(
        "ui: {} messages over 60 s ({gen_s:.1} s to make, ingest {ingest_us:.2} µs each), \
         {kept} α samples kept; UI CPU per frame (all panels, 1280x720): median {:.2} ms, \
         p95 {:.2} ms; tessellation median {:.2} ms",
        samples.len(),
        q(&mut ui_ms, 0.5),
        q(&mut ui_ms, 0.95),
        q(&mut tess_ms, 0.5)
    );
    Ok(())
}

/// A new estimate → the first frame that shows it: ingest, UI, 3D view, readback (the frame is
/// compared with the previous one to check the estimate is visible, not only processed).
fn estimate_latency(preference: AdapterPreference) -> Result<(), String> {
    use spirit_console::headless::HeadlessRenderer;
    let twin = Arc::new(TwinView::mockup()?);
    let make = |failure: bool| {
        SyntheticSession {
            duration_s: 2.0,
            failure_s: failure.then_some(0.0..10.0),
            ..SyntheticSession::default()
        }
        .messages(&twin)
    };
    let (calm, failing) = (make(false)?, make(true)?);
    let estimates: Vec<_> = failing
        .iter()
        .filter(|s| s.key.ends_with("perception/estimate"))
        .cloned()
        .collect();
    let mut model = ConsoleModel::new("demo", Arc::clone(&twin));
    for s in &calm {
        model.ingest(s);
    }
    let model = Arc::new(Mutex::new(model));
    let mut app = fixed_app(&model);
    let mut renderer = HeadlessRenderer::new(
        [1280, 720],
        preference,
        spirit_console::render::BackendChoice::Auto,
    )?;
    let mut previous = renderer.render(&mut app, 0.0)?;
    let mut ms = Vec::new();
    let mut visible = 0;
    for (i, e) in estimates.iter().take(15).enumerate() {
        let mut e = e.clone();
        // Alternate calm and failing Σ so every estimate changes the glyphs.
        if i % 2 == 1
            && let Some(c) = calm.iter().find(|s| s.key.ends_with("perception/estimate"))
        {
            e.payload.clone_from(&c.payload);
        }
        let t = Instant::now();
        spirit_console::source::lock(&model).ingest(&e);
        let frame = renderer.render(&mut app, 0.1 * (i + 1) as f64)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        if frame.as_raw() != previous.as_raw() {
            visible += 1;
        }
        previous = frame;
    }
    ms.sort_by(f64::total_cmp);
    println!(
        "estimate → frame on screen (1280x720, ingest + UI + 3D + readback, {} adapter): median {:.1} ms, max {:.1} ms; {visible}/{} frames changed",
        renderer.adapter_info().name,
        ms[ms.len() / 2],
        ms[ms.len() - 1],
        ms.len()
    );
    Ok(())
}

/// The whole console with 1 M-point clouds arriving at 10 Hz for 0.5 s, drawn offscreen: peak
/// memory of model + draw data + GPU buffers (the software rasteriser's are in process memory).
fn memory(preference: AdapterPreference) -> Result<(), String> {
    use spirit_console::headless::HeadlessRenderer;
    let twin = Arc::new(TwinView::mockup()?);
    let samples = SyntheticSession {
        duration_s: 0.5,
        cloud_points: 1_000_000,
        ..SyntheticSession::default()
    }
    .messages(&twin)?;
    let model = Arc::new(Mutex::new(ConsoleModel::new("demo", twin)));
    let mut app = fixed_app(&model);
    let mut renderer = HeadlessRenderer::new(
        [1280, 720],
        preference,
        spirit_console::render::BackendChoice::Auto,
    )?;
    let mut frames = 0;
    let mut on_screen = 0;
    for chunk in samples.chunks(100) {
        for s in chunk {
            spirit_console::source::lock(&model).ingest(s);
        }
        renderer.render(&mut app, f64::from(frames) * 0.1)?;
        on_screen = on_screen.max(app.view_mut().cloud_points);
        frames += 1;
    }
    let held_mb = samples.iter().map(|s| s.payload.len()).sum::<usize>() as f64 / 1e6;
    drop(samples);
    println!(
        "memory: {frames} frames with 1 M-point clouds (10 Hz, {on_screen} points on screen: sensor + registered + partition), peak RSS {:.0} MB including the {held_mb:.0} MB of \
         messages made in advance",
        peak_rss_mb()
    );
    Ok(())
}

/// Soak: `frames` offscreen frames of the whole console over a fixed model, RSS every 100, to
/// tell a leak in the render path from growth in the data path.
fn soak(frames: u32, preference: AdapterPreference) -> Result<(), String> {
    use spirit_console::headless::HeadlessRenderer;
    let twin = Arc::new(TwinView::mockup()?);
    let samples = SyntheticSession {
        duration_s: 2.0,
        ..SyntheticSession::default()
    }
    .messages(&twin)?;
    let model = Arc::new(Mutex::new(ConsoleModel::new("demo", twin)));
    for s in &samples {
        spirit_console::source::lock(&model).ingest(s);
    }
    let mut app = fixed_app(&model);
    let mut renderer = HeadlessRenderer::new(
        [1280, 720],
        preference,
        spirit_console::render::BackendChoice::Auto,
    )?;
    for f in 0..frames {
        renderer.render(&mut app, f64::from(f) * 0.2)?;
        if f % 100 == 0 {
            println!("soak frame {f}: RSS {:.1} MB", rss_mb());
        }
    }
    Ok(())
}

/// Soak of the data path alone: `seconds` of synthetic 1 kHz telemetry ingested, RSS every 60 s.
fn soak_ingest(seconds: u32) -> Result<(), String> {
    let twin = Arc::new(TwinView::mockup()?);
    let mut model = ConsoleModel::new("demo", Arc::clone(&twin));
    let start = SyntheticSession::default().start_ns;
    for k in 0..seconds / 2 {
        let samples = SyntheticSession {
            duration_s: 2.0,
            start_ns: start + i64::from(k) * 2_000_000_000,
            ..SyntheticSession::default()
        }
        .messages(&twin)?;
        for s in &samples {
            model.ingest(s);
        }
        if k % 30 == 0 {
            println!("soak-ingest {} s: RSS {:.1} MB", k * 2, rss_mb());
        }
    }
    Ok(())
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let preference = if args.iter().any(|a| a == "--gpu") {
        AdapterPreference::Gpu
    } else {
        AdapterPreference::Cpu
    };
    let mut sizes: Vec<usize> = Vec::new();
    let mut run_ui = args.is_empty();
    let mut run_latency = args.is_empty();
    let mut run_memory = args.is_empty();
    let mut it = args.iter().filter(|a| *a != "--gpu").peekable();
    while let Some(a) = it.next() {
        match a.as_str() {
            "view" => {
                while let Some(n) = it.peek().and_then(|n| n.parse().ok()) {
                    sizes.push(n);
                    it.next();
                }
            }
            "ui" => run_ui = true,
            "latency" => run_latency = true,
            "memory" => run_memory = true,
            "soak-ingest" => {
                let seconds = it.peek().and_then(|n| n.parse().ok()).unwrap_or(600);
                return soak_ingest(seconds);
            }
            "soak" => {
                let frames = it.peek().and_then(|n| n.parse().ok()).unwrap_or(1000);
                return soak(frames, preference);
            }
            other => {
                return Err(format!(
                    "unknown argument {other}: use view N…, ui, latency, memory, --gpu"
                ));
            }
        }
    }
    if args.is_empty() {
        sizes = vec![200_000, 1_000_000];
    }
    for n in sizes {
        view(n, preference)?;
    }
    if run_ui {
        ui()?;
    }
    if run_latency {
        estimate_latency(preference)?;
    }
    if run_memory {
        memory(preference)?;
    }
    Ok(())
}
