//! `spirit-console`: the operator/supervisor console (see the README for every flag).
//!
//! Modes: `--demo` embeds the whole simulated system; `--connect ENDPOINT` joins a running one;
//! `--replay FILE.mcap` plays a recording. `--headless` renders frames to PNG without a window.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Parser;
use spirit_console::app::{ConsoleApp, Feed, GpuInfo};
use spirit_console::headless::{AdapterPreference, HeadlessRenderer, wgpu_setup};
use spirit_console::model::{ConsoleModel, Deployment, TwinView};
use spirit_console::pacing::{AntialiasChoice, FpsLimit, FramePacer, VsyncChoice};
use spirit_console::pedal::{KeyPedal, PedalController, PedalInput};
use spirit_console::render::BackendChoice;
use spirit_console::source::{
    CHILD_FLAG, DemoOptions, EmbeddedDemo, LiveLink, ReplayPlayer, Role, child_main,
};
use spirit_core::authority::{PedalConfig, PedalMode};
use spirit_core::net::NetArgs;
use spirit_core::ros2::link::Ros2Config;
use spirit_core::runtime::{AuthorityRuleArgs, DEMO_ROBOT, PerceptionSource};
use spirit_core::sim::Scenario;

/// spirit console: shows the robot, perception, its uncertainty and the authority state.
// Command-line switches are independent booleans by nature.
#[allow(clippy::struct_excessive_bools)]
#[derive(Debug, Parser)]
#[command(name = "spirit-console", version)]
struct Args {
    /// Embed the whole simulated system (sim, sensor, haptic, perception, authority on zenoh
    /// loopback) and show it.
    #[arg(long, conflicts_with = "replay")]
    demo: bool,
    /// Scenario of the embedded demo.
    #[arg(long, value_enum, default_value = "failures", requires = "demo")]
    scenario: Scenario,
    /// Longest run of the embedded demo (s); its tasks repeat until then.
    #[arg(long, default_value_t = 3600.0)]
    duration: f64,
    /// Seed of the embedded demo.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The embedded demo's perception (`--beta`, or the learned `--models` [`--icp-refine`]).
    #[command(flatten)]
    perception: PerceptionSource,
    /// Play a recording (MCAP) on a timeline instead of a live link.
    #[arg(long, value_name = "FILE.mcap")]
    replay: Option<PathBuf>,
    /// A ROS 2 robot on rmw_zenoh: with `--connect`, the robot's config (topics and frames,
    /// `config/ros2/example.toml`) — the console links it to spirit as `spirit ros2` does; with
    /// `--demo`, the simulated robot runs as a ROS 2 robot (the file, or the built-in
    /// `config/ros2/sim.toml` when none is given).
    #[arg(long, value_name = "FILE.toml", num_args = 0..=1, default_missing_value = "",
          conflicts_with = "replay")]
    ros2: Option<String>,
    /// What the deployment must have, a TOML file: `nodes = ["sim", …]` (liveliness names that
    /// must be alive) and `[topics]` minimum rates (`"sensor/points" = 5.0`). The link panel
    /// flags a required node that is not alive and a topic under its rate. Without it the nodes
    /// are those alive and each topic is judged by its own rhythm; `--demo` requires the nodes
    /// it starts.
    #[arg(long, value_name = "FILE.toml", conflicts_with = "replay")]
    deployment: Option<PathBuf>,
    /// Who sits at the console: only an operator publishes the pedal.
    #[arg(long, value_enum, default_value = "operator")]
    role: Role,
    /// Robot name (`spirit/<robot>/…`).
    #[arg(long, default_value = DEMO_ROBOT)]
    robot: String,
    #[command(flatten)]
    net: NetArgs,
    /// Pedal key of the focused window (an egui key name: Space, F12, P, …).
    #[arg(long, default_value = "Space")]
    pedal_key: String,
    /// Read the pedal from this evdev device regardless of focus (Linux), e.g.
    /// /dev/input/by-id/usb-…-event-kbd.
    #[arg(long, value_name = "PATH")]
    pedal_device: Option<PathBuf>,
    /// Only this key code of the evdev device counts (Linux KEY_* number); any key by default.
    #[arg(long, requires = "pedal_device")]
    pedal_code: Option<u16>,
    /// Do not grab the evdev device (its presses then also reach other programs).
    #[arg(long, requires = "pedal_device")]
    no_grab: bool,
    /// A second pedal that forces assistance (α = ½; the authority refuses it without a fresh,
    /// finite estimate): a key of the focused window. None by default.
    #[arg(long, value_name = "KEY", conflicts_with = "assist_device")]
    assist_key: Option<String>,
    /// The force-assist pedal as an evdev device (Linux; another device than --pedal-device,
    /// since each is grabbed).
    #[arg(long, value_name = "PATH")]
    assist_device: Option<PathBuf>,
    /// Only this key code of the assist device counts.
    #[arg(long, requires = "assist_device")]
    assist_code: Option<u16>,
    /// Pedal mode (both pedals).
    #[arg(long, value_enum, default_value = "hold")]
    pedal_mode: PedalModeArg,
    /// Pedal debounce (ms).
    #[arg(long, default_value_t = 20.0)]
    pedal_debounce_ms: f64,
    /// Folder for recordings started from the console.
    #[arg(long, value_name = "DIR", default_value = "recordings")]
    record_dir: PathBuf,
    /// Render offscreen to PNG (no window, no display).
    #[arg(long)]
    headless: bool,
    /// Headless: frames to render.
    #[arg(long, default_value_t = 10, requires = "headless")]
    frames: u32,
    /// Headless: frame size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", requires = "headless")]
    size: String,
    /// Headless: output folder.
    #[arg(
        long,
        value_name = "DIR",
        default_value = "frames",
        requires = "headless"
    )]
    out: PathBuf,
    /// Headless: time between frames (ms) — wall time for live data, log time for replays.
    #[arg(long, default_value_t = 200, requires = "headless")]
    frame_interval_ms: u64,
    /// Headless live/demo: wait at most this long (s) for the first estimate and authority state.
    #[arg(long, default_value_t = 30.0, requires = "headless")]
    warmup_s: f64,
    /// Headless: use a GPU adapter if there is one (default: the software rasteriser, as CI).
    #[arg(long, requires = "headless")]
    gpu: bool,
    /// The wgpu backend, in a window and headless (auto: Vulkan/Metal/DX12 before GL; the
    /// WGPU_BACKEND variable still applies).
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Window: at most this many frames per second; 0 or absent: adaptive (as many as keep the
    /// console within --cpu-budget, between 4 and 60).
    #[arg(long, value_name = "FPS")]
    max_fps: Option<f64>,
    /// Window, adaptive frame rate: the console's CPU budget (cores, all its threads).
    #[arg(long, default_value_t = 0.75, value_name = "CORES")]
    cpu_budget: f64,
    /// The 3D view's resolution scale per axis, 0.25–1, fixed (window and headless; absent: full
    /// size headless, and in a window the adaptive pacer lowers it to 0.5 when even its lowest
    /// frame rate is over the CPU budget).
    #[arg(long, value_name = "SCALE")]
    render_scale: Option<f32>,
    /// Anti-aliased UI shapes (window and headless; auto: not on a software rasteriser, where
    /// egui's feathered edges cost triangles and fill every frame).
    #[arg(long, value_enum, default_value_t = AntialiasChoice::Auto)]
    antialias: AntialiasChoice,
    /// Window: wait for the display's vertical blank (auto: not on a software rasteriser, whose
    /// frames the pacer caps anyway).
    #[arg(long, value_enum, default_value_t = VsyncChoice::Auto)]
    vsync: VsyncChoice,
    /// The console's scheduling priority (nice, 0–19) for its GUI, render and link threads, so
    /// that a robot stack on the same machine (the embedded demo's own process) wins the CPU.
    #[arg(long, default_value_t = 10, value_name = "NICE")]
    gui_nice: i32,
    /// Window: close after this many seconds (tests, benchmarks).
    #[arg(long, value_name = "SECONDS")]
    quit_after: Option<f64>,
    /// Window: write a JSON report here when the window closes (the console's frame rate and
    /// CPU, the adapter, and the embedded demo's summary).
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    #[command(flatten)]
    rule: AuthorityRuleArgs,
    /// Internal: run the embedded system (the console starts itself with this).
    #[arg(long = "embedded-system-child", hide = true, value_name = "JSON")]
    embedded_system_child: Option<String>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PedalModeArg {
    Hold,
    Toggle,
}

fn parse_size(s: &str) -> anyhow::Result<[u32; 2]> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("--size {s}: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let w: u32 = w.parse().with_context(|| format!("--size {s}: width"))?;
    let h: u32 = h.parse().with_context(|| format!("--size {s}: height"))?;
    Ok([w, h])
}

/// A pedal's input: an evdev device when `device` is given, else a key of the window.
fn open_pedal_input(
    flag: &str,
    key: &str,
    device: Option<&PathBuf>,
    code: Option<u16>,
    grab: bool,
) -> anyhow::Result<Box<dyn PedalInput>> {
    if let Some(path) = device {
        #[cfg(target_os = "linux")]
        {
            let p = spirit_console::pedal::EvdevPedal::open(path, code, grab)
                .map_err(|e| anyhow::anyhow!("--{flag}-device {}: {e}", path.display()))?;
            return Ok(Box::new(p));
        }
        #[cfg(not(target_os = "linux"))]
        {
            let _ = (code, grab);
            bail!(
                "--{flag}-device {}: evdev input is Linux only",
                path.display()
            );
        }
    }
    let k = eframe::egui::Key::from_name(key).with_context(|| {
        format!("--{flag}-key {key}: not a key name (Space, Enter, F1–F35, A–Z, …)")
    })?;
    Ok(Box::new(KeyPedal::new(k)))
}

fn pedal_controller(args: &Args, config: PedalConfig) -> anyhow::Result<PedalController> {
    let teleop = open_pedal_input(
        "pedal",
        &args.pedal_key,
        args.pedal_device.as_ref(),
        args.pedal_code,
        !args.no_grab,
    )?;
    let controller = PedalController::new(teleop, config);
    if args.assist_key.is_none() && args.assist_device.is_none() {
        return Ok(controller);
    }
    if args.assist_key.as_deref() == Some(args.pedal_key.as_str()) && args.pedal_device.is_none() {
        bail!(
            "--assist-key {}: the same key as --pedal-key (one key cannot force both)",
            args.pedal_key
        );
    }
    let assist = open_pedal_input(
        "assist",
        args.assist_key.as_deref().unwrap_or_default(),
        args.assist_device.as_ref(),
        args.assist_code,
        !args.no_grab,
    )?;
    Ok(controller.with_assist(assist))
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "warn,spirit_console=info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    // The console's own child: the embedded system, no window (before parsing anything else).
    let argv: Vec<String> = std::env::args().collect();
    if argv.get(1).map(String::as_str) == Some(CHILD_FLAG) {
        let request = argv.get(2).map_or("", String::as_str);
        return child_main(request).map_err(anyhow::Error::msg);
    }
    let args = Args::parse();
    if args.embedded_system_child.is_some() {
        bail!("{CHILD_FLAG} must come first (the console passes it to itself)");
    }
    let rule = args.rule.rule().map_err(anyhow::Error::msg)?;
    let frame_tolerance_ns = args.rule.frame_tolerance_ns().map_err(anyhow::Error::msg)?;
    let limit = FpsLimit::from_flags(args.max_fps, args.cpu_budget).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        args.quit_after.is_none_or(|s| s.is_finite() && s > 0.0),
        "--quit-after must be a positive number of seconds"
    );
    anyhow::ensure!(
        (0..=19).contains(&args.gui_nice),
        "--gui-nice must lie in 0–19, got {}",
        args.gui_nice
    );
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0,
        "--duration must be a positive number of seconds, got {}",
        args.duration
    );
    anyhow::ensure!(
        args.pedal_debounce_ms.is_finite() && (0.0..=1000.0).contains(&args.pedal_debounce_ms),
        "--pedal-debounce-ms must lie in 0–1000, got {}",
        args.pedal_debounce_ms
    );
    let size = parse_size(&args.size)?;
    if let Some(s) = args.render_scale {
        anyhow::ensure!(
            s.is_finite() && (0.25..=1.0).contains(&s),
            "--render-scale must lie in 0.25–1, got {s}"
        );
    }
    let pedal_config = PedalConfig {
        mode: match args.pedal_mode {
            PedalModeArg::Hold => PedalMode::Hold,
            PedalModeArg::Toggle => PedalMode::Toggle,
        },
        debounce_ns: (args.pedal_debounce_ms * 1e6) as i64,
        ..PedalConfig::default()
    };
    let twin = Arc::new(TwinView::mockup().map_err(anyhow::Error::msg)?);
    let replay = match &args.replay {
        Some(path) => Some(ReplayPlayer::open(path)?),
        None => None,
    };
    let robot = replay
        .as_ref()
        .map_or(args.robot.clone(), |r| r.robot.clone());
    let mut model = ConsoleModel::new(robot.clone(), twin);
    if let Some(path) = &args.deployment {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading --deployment {}", path.display()))?;
        model.link.deployment =
            Deployment::parse(&text, &format!("--deployment {}", path.display()))
                .map_err(anyhow::Error::msg)?;
    } else if args.demo {
        model.link.deployment.nodes = spirit_core::runtime::demo_node_names(args.ros2.is_some())
            .iter()
            .map(|n| (*n).to_string())
            .collect();
    }
    let model = Arc::new(Mutex::new(model));
    let pedal = match args.role {
        Role::Operator if replay.is_none() => Some(pedal_controller(&args, pedal_config)?),
        _ => None,
    };
    let feed = if let Some(player) = replay {
        Feed::Replay(player)
    } else if args.demo {
        let options = DemoOptions {
            perception: args.perception.clone(),
            realtime: true,
            extra_listen: args.net.listen.clone(),
            rule,
            frame_tolerance_ns,
            ros2: match &args.ros2 {
                None => None,
                Some(p) if p.is_empty() => Some(Ros2Config::simulated_robot()),
                Some(p) => Some(ros2_config(std::path::Path::new(p))?),
            },
            ..DemoOptions::new(
                args.scenario,
                args.duration,
                args.seed,
                std::path::Path::new(spirit_core::runtime::DEFAULT_BETA_PATH),
            )
        };
        // Its own process: the robot stack keeps its priority when the console lowers its own.
        let program = std::env::current_exe().context("finding the console's executable")?;
        let demo = EmbeddedDemo::spawn(&options, &program).map_err(anyhow::Error::msg)?;
        lower_priority(args.gui_nice);
        let mut net = args.net.clone();
        // The embedded demo is the one place peer mode is the default (loopback, no router):
        // a peer also keeps retrying while the child starts, where a client would give up.
        net.mode = Some(spirit_core::net::ZenohMode::Peer);
        net.connect = vec![demo.endpoint().to_string()];
        net.listen.clear();
        net.no_multicast_scouting = true;
        let link = LiveLink::connect(&net, &robot, args.role, Arc::clone(&model))
            .map_err(anyhow::Error::msg)?;
        Feed::Live {
            link,
            demo: Some(demo),
        }
    } else {
        if args.net.connect.is_empty() && args.net.zenoh_config.is_none() {
            bail!(
                "say where the data comes from: --demo, --connect ENDPOINT or --replay FILE.mcap"
            );
        }
        lower_priority(args.gui_nice);
        let mut link = LiveLink::connect(&args.net, &robot, args.role, Arc::clone(&model))
            .map_err(anyhow::Error::msg)?;
        if let Some(path) = &args.ros2 {
            if path.is_empty() {
                bail!("--ros2 with --connect needs the robot's config: --ros2 FILE.toml");
            }
            link = link
                .with_ros2(&ros2_config(std::path::Path::new(path))?)
                .map_err(anyhow::Error::msg)?;
        }
        Feed::Live { link, demo: None }
    };
    let mut app = ConsoleApp::new(model, feed, args.role, pedal, pedal_config)
        .with_record_dir(args.record_dir.clone())
        .with_cue_player(if args.headless {
            None
        } else {
            spirit_console::cue::default_player()
        });
    if args.headless {
        return headless(app, &args, size);
    }
    let mut pacer = FramePacer::new(limit);
    if let Some(s) = args.render_scale {
        pacer.pin_render_scale(s);
    }
    app = app.with_pacer(pacer);
    if let Some(s) = args.quit_after {
        app.quit_after(Duration::from_secs_f64(s));
    }
    if let Some(path) = &args.report {
        app.report_to(path.clone());
    }
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_inner_size([1600.0, 900.0])
            .with_title("spirit console"),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: eframe::egui_wgpu::WgpuConfiguration {
            wgpu_setup: eframe::egui_wgpu::WgpuSetup::CreateNew(wgpu_setup(
                AdapterPreference::Gpu,
                args.backend,
            )),
            ..Default::default()
        },
        // egui's dithering adds noise per fragment against banding in gradients, which the
        // console's flat panels do not have; on a software rasteriser every fragment is CPU
        // time, and the headless renderer (egui-wgpu's own default) draws without it too.
        dithering: false,
        ..eframe::NativeOptions::default()
    };
    eframe::run_native(
        "spirit console",
        options,
        Box::new(move |cc| {
            let Some(state) = cc.wgpu_render_state.as_ref() else {
                return Err("eframe did not create a wgpu render state".into());
            };
            let info = state.adapter.get_info();
            let errors = spirit_console::render::install_error_handler(&state.device, &info);
            let point_path = spirit_console::render::install(state);
            let cpu_adapter = info.device_type == eframe::egui_wgpu::wgpu::DeviceType::Cpu;
            let present_mode = args.vsync.present_mode(cpu_adapter);
            let feathering = args.antialias.feathering(cpu_adapter);
            cc.egui_ctx
                .tessellation_options_mut(|o| o.feathering = feathering);
            app.set_present_mode(present_mode);
            tracing::info!(
                adapter = %info.name,
                backend = ?info.backend,
                device_type = ?info.device_type,
                points = point_path.label(),
                present = ?present_mode,
                feathering,
                "3D view"
            );
            app.set_gpu_info(GpuInfo {
                adapter: format!(
                    "{} · {:?} · {:?}",
                    info.name, info.backend, info.device_type
                ),
                cpu_adapter,
                point_path,
                errors,
            });
            if let Feed::Live { link, .. } = &app.feed {
                link.wake_on(&cc.egui_ctx);
            }
            // The view the operator left last time (camera, colours, k, filters).
            if let Some(settings) = cc
                .storage
                .and_then(|s| eframe::get_value(s, spirit_console::app::SETTINGS_KEY))
            {
                let (settings, changed): (spirit_console::ui::ViewSettings, _) =
                    spirit_console::ui::ViewSettings::sanitized(settings);
                if !changed.is_empty() {
                    tracing::warn!(
                        ?changed,
                        "restored view settings were out of range; those values were reset"
                    );
                }
                app.settings = settings;
            }
            cc.egui_ctx.set_theme(eframe::egui::Theme::Dark);
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("console window: {e}"))
}

/// Lowers this thread's priority (and so every thread started after it: eframe, wgpu and Mesa's
/// rasteriser workers, the zenoh link) below a robot stack on the same machine. Called after
/// the embedded system's process is started (a child inherits its parent's nice value and
/// could not raise it back).
fn lower_priority(nice: i32) {
    if nice == 0 {
        return;
    }
    match spirit_console::os::lower_thread_priority(nice) {
        Ok(n) => tracing::info!(nice = n, "console threads run below the robot stack"),
        Err(e) => tracing::warn!("{e}"),
    }
}

fn headless(mut app: ConsoleApp, args: &Args, size: [u32; 2]) -> anyhow::Result<()> {
    // No pacer headless: the scale asked for is the scale drawn.
    if let Some(s) = args.render_scale {
        app.set_render_scale(s);
    }
    let preference = if args.gpu {
        AdapterPreference::Gpu
    } else {
        AdapterPreference::Cpu
    };
    let mut renderer =
        HeadlessRenderer::new(size, preference, args.backend).map_err(anyhow::Error::msg)?;
    // Arrivals wake this context as they would a window's (the same path, measurable here).
    if let Feed::Live { link, .. } = &app.feed {
        link.wake_on(renderer.context());
    }
    let info = renderer.adapter_info();
    let feathering = args
        .antialias
        .feathering(info.device_type == eframe::egui_wgpu::wgpu::DeviceType::Cpu);
    renderer
        .context()
        .tessellation_options_mut(|o| o.feathering = feathering);
    eprintln!(
        "adapter: {} ({:?}, {:?})",
        info.name, info.device_type, info.backend
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let interval = Duration::from_millis(args.frame_interval_ms);
    let replaying = matches!(app.feed, Feed::Replay(_));
    if replaying {
        app.replay_step_secs = Some(interval.as_secs_f64());
    } else {
        // Live: wait until the system is up so the first frame shows it.
        let started = Instant::now();
        loop {
            let ready = {
                let m = spirit_console::source::lock(&app.model);
                m.scene.estimate.is_some() && m.scene.authority.is_some() && m.scene.cloud.is_some()
            };
            if ready {
                break;
            }
            if started.elapsed().as_secs_f64() > args.warmup_s {
                eprintln!(
                    "no estimate/authority state within {} s: rendering what there is",
                    args.warmup_s
                );
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    let t0 = Instant::now();
    let mut render_ms = Vec::new();
    for i in 0..args.frames {
        let t = Instant::now();
        let image = renderer
            .render(&mut app, t0.elapsed().as_secs_f64())
            .map_err(anyhow::Error::msg)?;
        render_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let path = args.out.join(format!("frame_{i:04}.png"));
        image
            .save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        if !replaying {
            std::thread::sleep(interval.saturating_sub(t.elapsed()));
        }
    }
    let mean = render_ms.iter().sum::<f64>() / render_ms.len().max(1) as f64;
    println!(
        "{}",
        serde_json::json!({
            "frames": args.frames,
            "out": args.out,
            "size": size,
            "render_scale": args.render_scale.unwrap_or(1.0),
            "feathering": feathering,
            "adapter": info.name,
            "device_type": format!("{:?}", info.device_type),
            "mean_frame_ms": mean,
        })
    );
    Ok(())
}

/// A ROS 2 config file (TOML, unknown keys refused), checked.
fn ros2_config(path: &std::path::Path) -> anyhow::Result<Ros2Config> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config: Ros2Config =
        toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    config
        .validate()
        .with_context(|| format!("ROS 2 config {}", path.display()))?;
    Ok(config)
}
