//! Screenshot tests of the console, rendered with wgpu on the software rasteriser (lavapipe):
//! deterministic synthetic data, a fixed clock, thresholds from `support`. A missing snapshot
//! fails; `UPDATE_SNAPSHOTS=1 cargo test -p spirit-console --test snapshots` writes it.

mod support;

use spirit_console::app::Feed;
use spirit_console::command::{Command, PedalView};
use spirit_console::model::{ConsoleModel, EventKind};
use spirit_console::pedal::PedalStatus;
use spirit_console::source::{ReplayPlayer, Role};
use spirit_console::synthetic::{SyntheticSession, to_mcap};
use spirit_console::ui::authority_panel;
use spirit_core::authority::PedalRequest;
use spirit_core::msg::RawSample;
use support::{app_of, harness, harness_ui, messages, model_of, twin, ui_snapshot, view_snapshot};

const FULL: [f32; 2] = [1280.0, 720.0];

fn nominal() -> Vec<RawSample> {
    messages(&SyntheticSession {
        duration_s: 12.0,
        ..SyntheticSession::default()
    })
}

fn failing() -> Vec<RawSample> {
    let mut s = messages(&SyntheticSession {
        duration_s: 12.0,
        failure_s: Some(8.0..13.0),
        ..SyntheticSession::default()
    });
    // And one message that does not decode: its notice must show.
    let last = s.last().map_or(0, |m| m.received_ns);
    s.push(RawSample {
        key: "spirit/demo/perception/estimate".into(),
        schema: Some("spirit.v1.Estimate".into()),
        payload: vec![0xff, 0xff, 0xff],
        received_ns: last,
    });
    s
}

#[test]
fn operator_view_nominal() {
    let model = model_of(&nominal());
    let a = model.scene.authority.clone().expect("authority state");
    assert!(!a.is_teleop(), "nominal data must give assistance");
    let mut h = harness(app_of(model, Feed::Fixed, Role::Operator), FULL);
    h.run();
    view_snapshot(&mut h, "operator_nominal");
}

#[test]
fn operator_view_during_a_perception_failure() {
    let model = model_of(&failing());
    let a = model.scene.authority.clone().expect("authority state");
    assert!(a.is_teleop(), "a large Σ must switch to teleop");
    assert!(
        model.notices.keys().any(|k| k == "perception/estimate"),
        "{:?}",
        model.notices
    );
    assert!(
        model.events.count(EventKind::Cue) >= 2,
        "a cue per authority change"
    );
    let mut h = harness(app_of(model, Feed::Fixed, Role::Operator), FULL);
    h.run();
    view_snapshot(&mut h, "operator_failure");
}

#[test]
fn supervisor_view_is_read_only() {
    let model = model_of(&nominal());
    let mut h = harness(app_of(model, Feed::Fixed, Role::Supervisor), FULL);
    h.run();
    view_snapshot(&mut h, "supervisor");
}

#[test]
fn replay_view_with_timeline() {
    let samples = failing();
    let bytes = to_mcap(&samples[..samples.len() - 1]).expect("mcap");
    let player = ReplayPlayer::from_bytes("session.mcap", &bytes).expect("replay");
    let start = player.span_ns().0;
    let model = ConsoleModel::new(player.robot.clone(), twin());
    let mut app = app_of(model, Feed::Replay(player), Role::Supervisor);
    app.push_command(Command::Seek(start + 9_500_000_000));
    app.push_command(Command::SetPlaying(false));
    let mut h = harness(app, FULL);
    h.run();
    {
        let m = spirit_console::source::lock(&h.state().model);
        assert_eq!(m.scene.authority.as_ref().map(|a| a.alpha), Some(1.0));
    }
    view_snapshot(&mut h, "replay");
}

#[test]
fn view3d_alone_at_a_fixed_camera() {
    let model = model_of(&nominal());
    let app = app_of(model, Feed::Fixed, Role::Operator);
    let mut view =
        spirit_console::ui::view3d::View3d::new(7, &spirit_console::source::lock(&app.model));
    let model = std::sync::Arc::clone(&app.model);
    let mut settings = app.settings.clone();
    settings.camera = spirit_console::render::OrbitCamera::preset(
        spirit_console::render::CameraPreset::Side,
        twin().task_center_in_world,
        None,
    );
    let mut h = harness_ui([640.0, 400.0], move |ui| {
        let m = spirit_console::source::lock(&model);
        view.show(ui, &m, &mut settings);
    });
    h.run();
    view_snapshot(&mut h, "view3d_side");
}

#[test]
fn authority_panel_in_teleop_is_pure_ui() {
    let model = model_of(&failing());
    let pedal = PedalView::Operator {
        status: PedalStatus {
            pressed: true,
            request: PedalRequest::ForceTeleop,
            input: "key Space (window focus only)".into(),
            error: None,
        },
        mode_label: "hold",
    };
    let mut h = harness_ui([340.0, 420.0], move |ui| {
        let mut commands = Vec::new();
        authority_panel::show(ui, &model, &pedal, &mut commands);
    });
    h.run();
    ui_snapshot(&mut h, "authority_teleop");
}
