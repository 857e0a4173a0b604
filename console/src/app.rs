//! [`ConsoleApp`]: the console application — where its data comes from ([`Feed`]), what the
//! user chose to see ([`ViewSettings`]), the pedal, and the frame: `logic` (feeds, pedal,
//! commands) then `ui` (panels that only read the model and push [`Command`]s, `crate::command`).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use eframe::egui;
use spirit_core::authority::{PedalConfig, PedalMode};
use spirit_core::net::wall_clock_ns;

use crate::command::{Command, PedalView, TimelineView};
use crate::model::{ConsoleModel, EventKind, Plots};
use crate::pacing::FramePacer;
use crate::pedal::{PedalController, PedalStatus};
use crate::render::{GpuErrors, PointPath};
use crate::source::{EmbeddedDemo, LiveLink, ReplayPlayer, Role, lock, log_recording};
use crate::ui::view3d::View3d;
use crate::ui::{
    ViewSettings, authority_panel, events_panel, fleet_strip, link_panel, plots, recording_panel,
    theme, timeline,
};

/// Where the data comes from.
// One Feed per console, never moved in a hot path: boxing the live variant would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum Feed {
    /// A zenoh link, with the embedded demo it joined (if `--demo`).
    Live {
        /// The link.
        link: LiveLink,
        /// The embedded system.
        demo: Option<EmbeddedDemo>,
    },
    /// A recording on a timeline.
    Replay(ReplayPlayer),
    /// Nothing live: the model is filled by the caller (tests, benchmarks).
    Fixed,
}

/// The console's clock: the wall clock, or a fixed time (tests: stable images).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// `wall_clock_ns()`.
    Wall,
    /// Always this (ns).
    Fixed(i64),
}

/// The device the console draws with, as the title bar shows it.
#[derive(Debug, Clone)]
pub struct GpuInfo {
    /// Adapter name, backend and type, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) · Vulkan · Cpu".
    pub adapter: String,
    /// A software rasteriser (the frame pacer's budget matters most there).
    pub cpu_adapter: bool,
    /// How the 3D view feeds points.
    pub point_path: PointPath,
    /// wgpu errors reported instead of aborting.
    pub errors: GpuErrors,
}

/// The application.
pub struct ConsoleApp {
    /// The shared model (the ingest thread writes it).
    pub model: Arc<Mutex<ConsoleModel>>,
    /// The data source.
    pub feed: Feed,
    /// The user's view choices.
    pub settings: ViewSettings,
    view: View3d,
    pedal: Option<PedalController>,
    pedal_config: PedalConfig,
    role: Role,
    clock: Clock,
    last_logic: Option<Instant>,
    /// Fixed replay step per frame (s) instead of wall time (headless rendering, tests).
    pub replay_step_secs: Option<f64>,
    frozen_plots: Option<Plots>,
    record_dir: PathBuf,
    last_alive_poll: Option<Instant>,
    commands: Vec<Command>,
    cue_player: Option<Box<dyn crate::cue::CuePlayer>>,
    /// Cues sounded (or, without a player, consumed) so far.
    pub cues_played: u64,
    pacer: Option<FramePacer>,
    started: Instant,
    gpu: Option<GpuInfo>,
    pending_present_mode: Option<eframe::egui_wgpu::wgpu::PresentMode>,
    quit_at: Option<Instant>,
    report: Option<PathBuf>,
}

impl ConsoleApp {
    /// A console over `model` fed by `feed`, for `role`; `pedal` is the operator's input.
    pub fn new(
        model: Arc<Mutex<ConsoleModel>>,
        feed: Feed,
        role: Role,
        pedal: Option<PedalController>,
        pedal_config: PedalConfig,
    ) -> Self {
        let (view, center) = {
            let m = lock(&model);
            (View3d::new(1, &m), m.twin.task_center_in_world)
        };
        let pedal = if role == Role::Operator { pedal } else { None };
        let settings = ViewSettings {
            camera: crate::render::OrbitCamera::preset(
                crate::render::CameraPreset::Robot,
                center,
                None,
            ),
            ..ViewSettings::default()
        };
        Self {
            model,
            feed,
            settings,
            view,
            pedal,
            pedal_config,
            role,
            clock: Clock::Wall,
            last_logic: None,
            replay_step_secs: None,
            frozen_plots: None,
            record_dir: PathBuf::from("recordings"),
            last_alive_poll: None,
            commands: Vec::new(),
            cue_player: None,
            cues_played: 0,
            pacer: None,
            started: Instant::now(),
            gpu: None,
            pending_present_mode: None,
            quit_at: None,
            report: None,
        }
    }

    /// Closes the window `after` from now (tests, benchmarks).
    pub fn quit_after(&mut self, after: std::time::Duration) {
        self.quit_at = Some(Instant::now() + after);
    }

    /// Writes [`Self::report`] to `path` when the window closes.
    pub fn report_to(&mut self, path: PathBuf) {
        self.report = Some(path);
    }

    /// What a run measured: the console's frames and CPU, the device, and — stopping it — the
    /// embedded system's summary (`spirit demo --json`'s object).
    pub fn report(&mut self) -> serde_json::Value {
        let demo = match &mut self.feed {
            Feed::Live { demo, .. } => demo.take().map(EmbeddedDemo::stop),
            _ => None,
        };
        let (cpu_cores, fps) = self.pacer.as_ref().and_then(FramePacer::overall).unzip();
        let status = self.pacer.as_ref().map(FramePacer::status);
        let model = lock(&self.model);
        serde_json::json!({
            "console": {
                "seconds": self.started.elapsed().as_secs_f64(),
                "frames": status.map(|s| s.frames),
                "mean_fps": fps,
                "cpu_cores": cpu_cores,
                "cpu_budget_cores": status.and_then(|s| s.budget_cores),
                "point_budget": status.and_then(|s| s.point_budget),
                "render_scale": status.map(|s| s.render_scale),
                "adapter": self.gpu.as_ref().map(|g| g.adapter.clone()),
                "point_path": self.gpu.as_ref().map(|g| g.point_path.label()),
                "wgpu_errors": self.gpu.as_ref().map(|g| g.errors.snapshot().0),
                "guidance_switches": model.switches.total,
                "flicker_switches": model.switches.flicker,
                "flicker_by_cause": model.switches.flicker_by_cause.iter()
                    .map(|(c, n)| (format!("{c:?}"), *n))
                    .collect::<std::collections::BTreeMap<_, _>>(),
                "stale_estimate_failsafes": model.switches.stale_failsafes,
            },
            "demo": match demo {
                Some(Ok(summary)) => summary,
                Some(Err(e)) => serde_json::json!({ "error": e }),
                None => serde_json::Value::Null,
            },
        })
    }

    /// Renders the 3D view at `scale` of its pixels per axis (see [`View3d::set_render_scale`]),
    /// for frames without a pacer (headless); a pacer decides it per frame instead.
    pub fn set_render_scale(&mut self, scale: f32) {
        self.view.set_render_scale(scale);
    }

    /// Paces live frames with `pacer` (a window); without one, live frames come every 33 ms.
    #[must_use]
    pub fn with_pacer(mut self, pacer: FramePacer) -> Self {
        self.pacer = Some(pacer);
        self
    }

    /// The device in use, shown in the title bar with any wgpu error it reported.
    pub fn set_gpu_info(&mut self, gpu: GpuInfo) {
        self.gpu = Some(gpu);
    }

    /// The window surface's present mode, applied on the next frame (eframe creates the surface
    /// before the adapter is known to the app).
    pub fn set_present_mode(&mut self, mode: eframe::egui_wgpu::wgpu::PresentMode) {
        self.pending_present_mode = Some(mode);
    }

    /// The frame pacer, if any.
    pub fn pacer(&self) -> Option<&FramePacer> {
        self.pacer.as_ref()
    }

    /// Uses `clock` for "now".
    #[must_use]
    pub fn with_clock(mut self, clock: Clock) -> Self {
        self.clock = clock;
        self
    }

    /// Sounds authority cues with `player` (a replay is silent).
    #[must_use]
    pub fn with_cue_player(mut self, player: Option<Box<dyn crate::cue::CuePlayer>>) -> Self {
        self.cue_player = player;
        self
    }

    /// Records into `dir`.
    #[must_use]
    pub fn with_record_dir(mut self, dir: PathBuf) -> Self {
        self.record_dir = dir;
        self
    }

    /// What the pedal is doing (None without a pedal).
    pub fn pedal_status(&self) -> Option<PedalStatus> {
        self.pedal.as_ref().map(PedalController::status)
    }

    /// The 3D view (benchmarks set big clouds on it).
    pub fn view_mut(&mut self) -> &mut View3d {
        &mut self.view
    }

    fn now_ns(&self) -> i64 {
        match self.clock {
            Clock::Wall => match &self.feed {
                Feed::Replay(p) => p.position_ns,
                _ => wall_clock_ns(),
            },
            Clock::Fixed(t) => t,
        }
    }

    /// Advances feeds and the pedal, applies queued commands. Called every frame before `show`.
    pub fn logic(&mut self, ctx: &egui::Context) {
        let now = Instant::now();
        let dt = self
            .replay_step_secs
            .unwrap_or_else(|| self.last_logic.map_or(0.0, |t| (now - t).as_secs_f64()));
        self.last_logic = Some(now);
        match &mut self.feed {
            Feed::Replay(player) => {
                player.advance(dt, &mut lock(&self.model));
                if player.playing {
                    ctx.request_repaint();
                }
            }
            Feed::Live { link, demo } => {
                link.frame_started();
                let poll_due = self
                    .last_alive_poll
                    .is_none_or(|t| (now - t).as_secs_f64() > 0.2);
                if poll_due {
                    self.last_alive_poll = Some(now);
                    poll_network(link, &self.model);
                }
                if let Some(d) = demo.as_mut()
                    && !d.is_running()
                {
                    lock(&self.model).log(
                        wall_clock_ns(),
                        EventKind::Link,
                        "the embedded demo stopped",
                    );
                    if let Some(d) = demo.take()
                        && let Err(e) = d.stop()
                    {
                        lock(&self.model).log(wall_clock_ns(), EventKind::Link, e);
                    }
                }
                // The live view keeps moving at the pacer's rate; the ingest thread wakes it at
                // once only for an authority change.
                let wait = match &mut self.pacer {
                    Some(p) => {
                        p.set_points_total(self.view.cloud_points_available);
                        let wait = p.frame(
                            self.started.elapsed().as_secs_f64(),
                            crate::os::process_cpu_secs(),
                        );
                        self.view.set_point_budget(p.point_budget());
                        self.view.set_render_scale(p.render_scale());
                        wait
                    }
                    None => std::time::Duration::from_millis(33),
                };
                link.set_frame_interval(wait);
                ctx.request_repaint_after(wait);
            }
            Feed::Fixed => {}
        }
        if let Some(pedal) = &mut self.pedal {
            ctx.input(|i| pedal.keyboard(&|k| i.key_down(k)));
            let t = match self.clock {
                Clock::Wall => wall_clock_ns(),
                Clock::Fixed(t) => t,
            };
            if let Some((request, pressed)) = pedal.update(t)
                && let Feed::Live { link, .. } = &self.feed
                && let Err(e) = link.publish_pedal(request, pressed)
            {
                lock(&self.model).log(t, EventKind::Link, e);
            }
        }
        for c in std::mem::take(&mut self.commands) {
            self.apply(c);
        }
        if self.quit_at.is_some_and(|t| now >= t) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        let cues: Vec<f64> = lock(&self.model).pending_cues.drain(..).collect();
        // A replay is silent: nothing it shows is happening now.
        let audible = !matches!(self.feed, Feed::Replay(_));
        for alpha in cues {
            self.cues_played += 1;
            if audible && let Some(p) = &mut self.cue_player {
                p.play(crate::cue::Cue::for_alpha(alpha));
            }
        }
    }

    #[allow(clippy::needless_pass_by_value)] // commands are consumed as they are applied
    fn apply(&mut self, command: Command) {
        let now = self.now_ns();
        match command {
            Command::SetPlotsPaused(p) => {
                self.settings.plots_paused = p;
                self.frozen_plots = p.then(|| lock(&self.model).plots.clone());
            }
            Command::TogglePedalMode => {
                self.pedal_config.mode = match self.pedal_config.mode {
                    PedalMode::Hold => PedalMode::Toggle,
                    PedalMode::Toggle => PedalMode::Hold,
                };
                if let Some(p) = self.pedal.take() {
                    self.pedal = Some(p.with_config(self.pedal_config));
                }
            }
            Command::StartRecording => {
                if let Feed::Live { link, .. } = &mut self.feed {
                    // The robot shown is the one recorded (a supervisor may show another than
                    // its own); the name says which.
                    let robot = lock(&self.model).robot.clone();
                    let name = format!("spirit-{robot}-{}.mcap", now / 1_000_000_000);
                    let path = self.record_dir.join(name);
                    let result = std::fs::create_dir_all(&self.record_dir)
                        .map_err(|e| format!("{}: {e}", self.record_dir.display()))
                        .and_then(|()| link.start_recording(&robot, &path));
                    let text = match result {
                        Ok(()) => format!("recording started: {}", path.display()),
                        Err(e) => format!("recording refused: {e}"),
                    };
                    lock(&self.model).log(now, EventKind::Recording, text);
                }
            }
            Command::StopRecording => {
                if let Feed::Live { link, .. } = &mut self.feed {
                    match link.stop_recording() {
                        Ok(Some(stats)) => log_recording(&mut lock(&self.model), &stats),
                        Ok(None) => {}
                        Err(e) => lock(&self.model).log(now, EventKind::Recording, e),
                    }
                }
            }
            Command::SetPlaying(p) => {
                if let Feed::Replay(player) = &mut self.feed {
                    player.playing = p;
                }
            }
            Command::SetSpeed(s) => {
                if let Feed::Replay(player) = &mut self.feed {
                    player.speed = s;
                }
            }
            Command::Seek(t) => {
                if let Feed::Replay(player) = &mut self.feed {
                    player.seek(t, &mut lock(&self.model));
                }
            }
            Command::WatchRobot(robot) => self.watch_robot(&robot, now),
        }
    }

    /// Shows `robot` instead of the robot shown now: the link already keeps its model (a
    /// supervisor's link watches every robot it hears of), so the next frame draws it — its
    /// last minute of plots, its newest cloud and estimate, its events. An operator's console
    /// refuses (its pedal drives its own robot), and says so.
    fn watch_robot(&mut self, robot: &str, now: i64) {
        let Feed::Live { link, .. } = &self.feed else {
            return;
        };
        if !link.can_switch() {
            lock(&self.model).log(
                now,
                EventKind::Link,
                format!(
                    "showing robot {robot} refused: an operator console stays on robot {}",
                    link.home_robot()
                ),
            );
            return;
        }
        let Some(next) = link.model_of(robot) else {
            lock(&self.model).log(
                now,
                EventKind::Link,
                format!("robot {robot} is not watched (see the events of when it appeared)"),
            );
            return;
        };
        if Arc::ptr_eq(&next, &self.model) {
            return;
        }
        // The network as heard now, not at the last poll (up to 0.2 s ago): a model created at
        // that poll may not yet know the robots heard since, and its strip would lack them on
        // the first frame it is shown (issue #19: a flaky switch-back in `live.rs`).
        NetworkSnapshot::of(link).apply(robot, &mut lock(&next), wall_clock_ns());
        let previous = std::mem::replace(&mut self.model, next);
        let previous = lock(&previous).robot.clone();
        // The cloud layer is keyed by the model's cloud generation: another model's may
        // coincide.
        self.view.forget_cloud();
        self.frozen_plots = None;
        self.settings.plots_paused = false;
        let recording = link.recording_path().map(|p| p.display().to_string());
        let mut m = lock(&self.model);
        m.log(
            now,
            EventKind::Link,
            format!("showing robot {robot} (was {previous})"),
        );
        if let Some(path) = recording {
            m.log(
                now,
                EventKind::Recording,
                format!("still recording robot {previous} to {path}"),
            );
        }
    }

    /// The title bar's second line: adapter, point path, frame rate against the CPU budget, and
    /// the newest wgpu error (the console keeps running after one).
    fn device_line(&self, ui: &mut egui::Ui) {
        let Some(gpu) = &self.gpu else {
            return;
        };
        ui.horizontal_wrapped(|ui| {
            let mut text = format!("{} · points: {}", gpu.adapter, gpu.point_path.label());
            if let Some(p) = &self.pacer {
                let s = p.status();
                let fps = s.measured_fps.unwrap_or(s.target_fps);
                let _ = write!(text, " · {fps:.0} frames/s");
                let _ = match (s.budget_cores, s.cpu_cores) {
                    (Some(b), Some(c)) => write!(
                        text,
                        " (adaptive: console CPU {c:.2} of {b:.2} core{})",
                        if gpu.cpu_adapter {
                            ", software rasteriser"
                        } else {
                            ""
                        }
                    ),
                    (Some(b), None) => write!(text, " (adaptive, {b:.2} core budget)"),
                    (None, _) => write!(text, " (capped at {:.0})", s.target_fps),
                };
            }
            ui.label(egui::RichText::new(text).small().color(theme::MUTED));
            let (count, latest) = gpu.errors.snapshot();
            if let Some(e) = latest {
                ui.label(
                    egui::RichText::new(format!("{count} wgpu error(s), newest: {e}"))
                        .small()
                        .color(theme::ALARM),
                );
            }
        });
    }

    /// Queues a command as if a panel had sent it.
    pub fn push_command(&mut self, command: Command) {
        self.commands.push(command);
    }

    /// Draws every panel into `ui`.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let model_arc = Arc::clone(&self.model);
        let model = lock(&model_arc);
        let now = self.now_ns();
        let mut commands = Vec::new();
        let pedal_view = match &self.pedal {
            Some(p) => PedalView::Operator {
                status: p.status(),
                mode_label: match self.pedal_config.mode {
                    PedalMode::Hold => "hold",
                    PedalMode::Toggle => "toggle",
                },
            },
            None => match (&self.feed, self.role) {
                (Feed::Replay(_), _) => PedalView::Replay,
                (_, Role::Supervisor) => PedalView::ReadOnly,
                (_, Role::Operator) => PedalView::NoInput,
            },
        };
        let (source_label, dropped) = match &self.feed {
            Feed::Live {
                demo: Some(d),
                link,
            } => (format!("embedded demo ({})", d.endpoint()), link.dropped()),
            Feed::Live { link, .. } => ("live".to_string(), link.dropped()),
            Feed::Replay(p) => (format!("replay {}", p.name), 0),
            Feed::Fixed => ("fixed data".to_string(), 0),
        };
        let ros2 = match &self.feed {
            Feed::Live { link, .. } => link.ros2_stats(),
            _ => None,
        };
        egui::Panel::top("title").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label(egui::RichText::new("spirit console").strong().size(18.0));
                let role = match self.role {
                    Role::Operator => egui::RichText::new("OPERATOR")
                        .strong()
                        .color(theme::ASSIST),
                    Role::Supervisor => egui::RichText::new("SUPERVISOR · read-only")
                        .strong()
                        .color(theme::MUTED),
                };
                ui.label(role);
                ui.label(format!("robot {}", model.robot));
                ui.label(egui::RichText::new(source_label).color(theme::MUTED));
                // Which estimator the robot runs (the estimate's method: ransac+icp, rt+gp, …).
                if let Some(e) = &model.scene.estimate {
                    ui.label(
                        egui::RichText::new(format!("estimator {}", e.method)).color(theme::MUTED),
                    );
                }
                // Every robot this identity hears of, at a glance: its alive nodes and its
                // authority (α, source, reason; how old when it is not current); a supervisor
                // clicks one to show it.
                let switchable = matches!(&self.feed, Feed::Live { link, .. } if link.can_switch());
                fleet_strip::show(ui, &model, wall_clock_ns(), switchable, &mut commands);
                if let Feed::Live { link, .. } = &self.feed {
                    ui.separator();
                    recording_panel::show(ui, link.recording_path(), &mut commands);
                }
            });
            self.device_line(ui);
            if let Feed::Replay(player) = &self.feed {
                timeline::show(ui, &timeline_view(player), &mut commands);
            }
        });
        egui::Panel::bottom("events")
            .exact_size(150.0)
            .resizable(false)
            .show(ui, |ui| {
                let ViewSettings {
                    event_kinds,
                    event_filter,
                    ..
                } = &mut self.settings;
                let seekable = matches!(self.feed, Feed::Replay(_));
                events_panel::show(
                    ui,
                    &model,
                    event_kinds,
                    event_filter,
                    seekable,
                    &mut commands,
                );
            });
        egui::Panel::left("authority")
            .exact_size(330.0)
            .resizable(false)
            .show(ui, |ui| {
                authority_panel::show(ui, &model, &pedal_view, &mut commands);
                ui.separator();
                ui.label(egui::RichText::new("link").strong());
                link_panel::show(
                    ui,
                    &model,
                    now,
                    dropped,
                    matches!(self.feed, Feed::Live { .. }),
                );
                if let Some(stats) = &ros2 {
                    link_panel::ros2(ui, stats, model.ros2_nodes.as_ref());
                }
            });
        egui::Panel::right("plots")
            .exact_size(380.0)
            .resizable(false)
            .show(ui, |ui| {
                let plots_model;
                let shown: &ConsoleModel = if let Some(frozen) = &self.frozen_plots {
                    plots_model = ConsoleModel {
                        plots: frozen.clone(),
                        ..ConsoleModel::new(model.robot.clone(), Arc::clone(&model.twin))
                    };
                    &plots_model
                } else {
                    &model
                };
                if let Feed::Replay(player) = &self.feed {
                    // A recording is reviewed whole: its plots span it, with the play head.
                    plots::show_recording(ui, &timeline_view(player), &mut commands);
                } else {
                    plots::show(ui, shown, self.settings.plots_paused, &mut commands);
                }
            });
        egui::CentralPanel::default().show(ui, |ui| {
            self.view.show(ui, &model, &mut self.settings);
        });
        drop(model);
        self.commands.extend(commands);
    }
}

/// Storage key of the persisted [`ViewSettings`].
pub const SETTINGS_KEY: &str = "spirit-console/view-settings";

impl eframe::App for ConsoleApp {
    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, SETTINGS_KEY, &self.settings);
    }

    fn logic(&mut self, ctx: &egui::Context, frame: &mut eframe::Frame) {
        if let Some(present_mode) = self.pending_present_mode.take()
            && let Some(mut config) = frame.wgpu_surface_config()
        {
            config.present_mode = present_mode;
            frame.set_wgpu_surface_config(config);
        }
        ConsoleApp::logic(self, ctx);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }

    fn on_exit(&mut self) {
        let Some(path) = self.report.take() else {
            return;
        };
        let report = self.report();
        let text = serde_json::to_string_pretty(&report).unwrap_or_default();
        if let Err(e) = std::fs::write(&path, text) {
            tracing::error!("writing the report {}: {e}", path.display());
        }
    }
}

/// What the link has heard of the network, as one snapshot: which robots and nodes are alive,
/// every robot's newest authority state, names used twice, the ROS 2 nodes.
struct NetworkSnapshot {
    home: String,
    alive: std::collections::BTreeSet<String>,
    robots: std::collections::BTreeMap<String, std::collections::BTreeSet<String>>,
    fleet: std::collections::BTreeMap<String, spirit_core::net::RobotAuthority>,
    same_name: std::collections::BTreeMap<String, std::collections::BTreeMap<String, usize>>,
    ros2_nodes: Option<std::collections::BTreeSet<String>>,
}

impl NetworkSnapshot {
    fn of(link: &LiveLink) -> Self {
        Self {
            home: link.home_robot().to_string(),
            alive: link.alive(),
            robots: link.robots(),
            fleet: link.fleet(),
            same_name: link.same_name(),
            ros2_nodes: link.ros2_nodes(),
        }
    }

    /// Writes the snapshot into `robot`'s model.
    fn apply(&self, robot: &str, m: &mut ConsoleModel, now: i64) {
        // The home robot's nodes come from its own liveliness subscription (an operator's ACL
        // may not let it hear `spirit/*/alive/**`); the others' from the fleet's.
        let nodes = if robot == self.home {
            self.alive.clone()
        } else {
            self.robots.get(robot).cloned().unwrap_or_default()
        };
        m.set_alive(nodes, now);
        m.set_robots(self.robots.clone(), now);
        m.fleet.clone_from(&self.fleet);
        m.set_same_name(self.same_name.clone(), now);
        // The ROS 2 link belongs to the console's own robot.
        if robot == self.home
            && let Some(nodes) = &self.ros2_nodes
        {
            m.set_ros2_nodes(nodes.clone(), now);
        }
    }
}

/// The network's state into every model the link keeps; a supervisor's link starts watching the
/// robots it has not seen before (said in the shown model's events).
fn poll_network(link: &mut LiveLink, shown: &Arc<Mutex<ConsoleModel>>) {
    let now = wall_clock_ns();
    let snapshot = NetworkSnapshot::of(link);
    let heard: std::collections::BTreeSet<String> = snapshot
        .robots
        .keys()
        .chain(snapshot.fleet.keys())
        .cloned()
        .collect();
    let said = link.watch(heard);
    for (robot, model) in link.models() {
        snapshot.apply(&robot, &mut lock(&model), now);
    }
    if !said.is_empty() {
        let mut m = lock(shown);
        for text in said {
            m.log(now, EventKind::Link, text);
        }
    }
}

/// What the timeline shows of `player`.
fn timeline_view(player: &ReplayPlayer) -> TimelineView<'_> {
    TimelineView {
        name: &player.name,
        playing: player.playing,
        speed: player.speed,
        span_ns: player.span_ns(),
        position_ns: player.position_ns,
        applied: player.applied(),
        len: player.len(),
        truncated: player.truncated.as_deref(),
        overview: &player.overview,
    }
}
