//! [`ConsoleApp`]: the console application — where its data comes from ([`Feed`]), what the
//! user chose to see ([`ViewSettings`]), the pedal, and the frame: `logic` (feeds, pedal,
//! commands) then `ui` (panels that only read the model and push [`Command`]s).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use eframe::egui;
use spirit_core::authority::{PedalConfig, PedalMode};
use spirit_core::net::wall_clock_ns;

use crate::model::{ConsoleModel, EventKind, Plots};
use crate::pedal::{PedalController, PedalStatus};
use crate::source::{EmbeddedDemo, LiveLink, ReplayPlayer, Role, lock, log_recording};
use crate::ui::view3d::View3d;
use crate::ui::{
    ViewSettings, authority_panel, events_panel, link_panel, plots, recording_panel, theme,
    timeline,
};

/// What UI code asks the app to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Freeze or resume the plots.
    SetPlotsPaused(bool),
    /// Switch the pedal between hold and toggle.
    TogglePedalMode,
    /// Start recording to a new file in the recording folder.
    StartRecording,
    /// Stop recording.
    StopRecording,
    /// Replay: play or pause.
    SetPlaying(bool),
    /// Replay: speed factor.
    SetSpeed(f64),
    /// Replay: move the head (ns, log time).
    Seek(i64),
}

/// The pedal as the authority panel shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum PedalView {
    /// Supervisor: no pedal, nothing published.
    ReadOnly,
    /// Replay: nothing is live, so there is nothing to override.
    Replay,
    /// Operator without a pedal input (a configuration problem, shown as one).
    NoInput,
    /// Operator: what the pedal is doing.
    Operator {
        /// Level, request, input, error.
        status: PedalStatus,
        /// `hold` or `toggle`.
        mode_label: &'static str,
    },
}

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
        }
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
                    let alive = link.alive();
                    lock(&self.model).set_alive(alive, wall_clock_ns());
                }
                if let Some(d) = demo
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
                // The live view keeps moving; estimates also wake it from the ingest thread.
                ctx.request_repaint_after(std::time::Duration::from_millis(33));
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
                    let name = format!("spirit-{}.mcap", now / 1_000_000_000);
                    let path = self.record_dir.join(name);
                    let result = std::fs::create_dir_all(&self.record_dir)
                        .map_err(|e| format!("{}: {e}", self.record_dir.display()))
                        .and_then(|()| link.start_recording(&path));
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
        }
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
                if let Feed::Live { link, .. } = &self.feed {
                    ui.separator();
                    recording_panel::show(ui, link.recording_path(), &mut commands);
                }
            });
            if let Feed::Replay(player) = &self.feed {
                timeline::show(ui, player, &mut commands);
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
                events_panel::show(ui, &model, event_kinds, event_filter);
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
                plots::show(ui, shown, self.settings.plots_paused, &mut commands);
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

    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        ConsoleApp::logic(self, ctx);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}
