//! Console figures (issue #4): the 3D view's frame rate with many points, the UI's CPU time per
//! frame with all panels and 60 s of 1 kHz data, and peak memory with 1 M points.
//!
//! `cargo bench -p spirit-console --bench console -- [view N…] [ui] [latency] [memory] [--gpu]`
//! (`fleet [ROBOTS] [SECONDS]`: a supervisor's console on several robots through a router)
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

/// A supervisor's console on `robots` robots replayed at real time through one zenoh router
/// (each robot a client publishing a synthetic 1 kHz session with 10 Hz clouds, as
/// `spirit replay` does; the console a client too), for `seconds`: the UI thread's CPU time per
/// frame at 30 frames/s (egui pass with every panel and the 3D view's layers, plus
/// tessellation; no painting), and every 2 s a switch to the next robot, counted in frames until
/// a frame shows that robot with its authority state and its cloud.
fn fleet(robots: usize, seconds: f64) -> Result<(), String> {
    use spirit_console::command::Command;
    use spirit_console::source::{LiveLink, lock};
    use spirit_core::net::{NetArgs, Node, ZenohMode};
    let twin = Arc::new(TwinView::mockup()?);
    let port = spirit_core::runtime::free_loopback_port().map_err(|e| e.to_string())?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let dir = std::env::temp_dir().join(format!("spirit-fleet-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let router_config = dir.join("router.json5");
    std::fs::write(
        &router_config,
        format!(
            "{{ mode: \"router\", listen: {{ endpoints: [\"{endpoint}\"] }}, \
             scouting: {{ multicast: {{ enabled: false }} }} }}"
        ),
    )
    .map_err(|e| e.to_string())?;
    let router = Node::open(
        &NetArgs {
            zenoh_config: Some(router_config),
            ..NetArgs::default()
        },
        "router",
        "router",
    )
    .map_err(|e| format!("router: {e}"))?;
    let client = NetArgs {
        mode: Some(ZenohMode::Client),
        connect: vec![endpoint],
        no_multicast_scouting: true,
        ..NetArgs::default()
    };
    let names: Vec<String> = (1..=robots).map(|i| format!("r{i}")).collect();
    let mut replays = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let session = SyntheticSession {
            duration_s: seconds + 10.0,
            // Each robot fails at another time: their α differ on screen.
            failure_s: Some((3.0 + 2.0 * i as f64)..(5.0 + 2.0 * i as f64)),
            ..SyntheticSession::default()
        };
        let bytes = spirit_console::synthetic::to_mcap(&session.messages(&twin)?)?;
        let node = Node::open(&client, name, "replay").map_err(|e| format!("{name}: {e}"))?;
        let replay = std::thread::Builder::new()
            .name(format!("replay-{name}"))
            .spawn(move || {
                spirit_core::runtime::replay(
                    &node,
                    &bytes,
                    spirit_core::runtime::ReplayOptions { speed: 1.0 },
                )
            })
            .map_err(|e| format!("replay thread: {e}"))?;
        replays.push(replay);
    }
    let model = Arc::new(Mutex::new(ConsoleModel::new(names[0].clone(), twin)));
    let link = LiveLink::connect(&client, &names[0], Role::Supervisor, Arc::clone(&model))?;
    let mut app = ConsoleApp::new(
        model,
        Feed::Live { link, demo: None },
        Role::Supervisor,
        None,
        PedalConfig::default(),
    );
    let ctx = egui::Context::default();
    let input = || egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(1600.0, 900.0),
        )),
        ..egui::RawInput::default()
    };
    let frame = |app: &mut ConsoleApp| {
        let wall = Instant::now();
        let cpu = spirit_console::os::thread_cpu_secs().unwrap_or(f64::NAN);
        let out = ctx.run_ui(input(), |ui| {
            app.logic(ui.ctx());
            app.show(ui);
        });
        let _ = ctx.tessellate(out.shapes, 1.0);
        (
            (spirit_console::os::thread_cpu_secs().unwrap_or(f64::NAN) - cpu) * 1e3,
            wall.elapsed().as_secs_f64() * 1e3,
        )
    };
    let interval = std::time::Duration::from_secs_f64(1.0 / 30.0);
    // Until every robot is watched and has sent its authority state and a cloud.
    let ready = |app: &ConsoleApp| match &app.feed {
        Feed::Live { link, .. } => names.iter().all(|r| {
            link.model_of(r).is_some_and(|m| {
                let m = lock(&m);
                m.scene.authority.is_some() && m.scene.cloud.is_some()
            })
        }),
        _ => false,
    };
    let start = Instant::now();
    while !ready(&app) {
        if start.elapsed().as_secs_f64() > 20.0 {
            return Err("the robots did not all arrive within 20 s".into());
        }
        frame(&mut app);
        std::thread::sleep(interval);
    }
    let (mut cpu_ms, mut wall_ms, mut switch_frames, mut switch_cpu_ms) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let start = Instant::now();
    let mut n = 0usize;
    let mut next = 1 % robots;
    while start.elapsed().as_secs_f64() < seconds {
        n += 1;
        let t = Instant::now();
        if n.is_multiple_of(60) {
            let want = &names[next];
            app.push_command(Command::WatchRobot(want.clone()));
            let mut frames = 0;
            loop {
                let (c, w) = frame(&mut app);
                frames += 1;
                if frames == 1 {
                    switch_cpu_ms.push(c);
                }
                cpu_ms.push(c);
                wall_ms.push(w);
                let m = lock(&app.model);
                if m.robot == *want && m.scene.authority.is_some() && m.scene.cloud.is_some() {
                    break;
                }
                drop(m);
                if frames > 300 {
                    return Err(format!("robot {want} never shown"));
                }
                std::thread::sleep(interval);
            }
            switch_frames.push(frames);
            next = (next + 1) % robots;
        } else {
            let (c, w) = frame(&mut app);
            cpu_ms.push(c);
            wall_ms.push(w);
        }
        std::thread::sleep(interval.saturating_sub(t.elapsed()));
    }
    let dropped = match &app.feed {
        Feed::Live { link, .. } => link.dropped(),
        _ => 0,
    };
    let q = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p) as usize]
    };
    println!(
        "fleet: {robots} robots replayed through one router, supervisor console 1600x900, \
         {} frames: UI thread CPU per frame median {:.2} ms, p95 {:.2} ms, max {:.2} ms \
         (wall median {:.2} ms, p95 {:.2} ms); {} switches, frames until the robot switched to \
         is shown: max {} (CPU of that frame median {:.2} ms, max {:.2} ms); samples dropped {dropped}",
        cpu_ms.len(),
        q(&mut cpu_ms, 0.5),
        q(&mut cpu_ms, 0.95),
        q(&mut cpu_ms, 1.0),
        q(&mut wall_ms, 0.5),
        q(&mut wall_ms, 0.95),
        switch_frames.len(),
        switch_frames.iter().max().copied().unwrap_or(0),
        q(&mut switch_cpu_ms, 0.5),
        q(&mut switch_cpu_ms, 1.0),
    );
    drop(app);
    for r in replays {
        let _ = r.join();
    }
    drop(router);
    let _ = std::fs::remove_dir_all(&dir);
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
            "fleet" => {
                let robots = it.peek().and_then(|n| n.parse().ok()).unwrap_or(4);
                it.next();
                let seconds = it.peek().and_then(|n| n.parse().ok()).unwrap_or(20.0);
                return fleet(robots, seconds);
            }
            "soak" => {
                let frames = it.peek().and_then(|n| n.parse().ok()).unwrap_or(1000);
                return soak(frames, preference);
            }
            other => {
                return Err(format!(
                    "unknown argument {other}: use view N…, ui, latency, memory, fleet [ROBOTS] [SECONDS], soak N, soak-ingest S, --gpu"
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
