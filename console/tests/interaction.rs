//! Interaction without a GPU: egui_kittest drives the console by key events and accessible
//! labels; the pedal goes through the same [`KeyPedal`] a foot switch (a HID keyboard) uses.

mod support;

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use spirit_console::app::{ConsoleApp, Feed};
use spirit_console::source::Role;
use spirit_console::synthetic::SyntheticSession;
use spirit_core::authority::PedalRequest;
use support::{app_of, messages, model_of};

fn harness(app: ConsoleApp) -> Harness<'static, ConsoleApp> {
    Harness::builder()
        .with_size([1280.0, 720.0])
        .build_ui_state(
            |ui, app: &mut ConsoleApp| {
                app.logic(ui.ctx());
                app.show(ui);
            },
            app,
        )
}

fn session() -> Vec<spirit_core::msg::RawSample> {
    messages(&SyntheticSession {
        duration_s: 2.0,
        ..SyntheticSession::default()
    })
}

#[test]
fn holding_the_pedal_key_requests_teleop_and_releasing_ends_it() {
    let app = app_of(model_of(&session()), Feed::Fixed, Role::Operator);
    let mut h = harness(app);
    h.run();
    assert_eq!(h.state().pedal_status().map(|s| s.pressed), Some(false));
    h.key_down(eframe::egui::Key::Space);
    h.run();
    let s = h.state().pedal_status().expect("operator pedal");
    assert!(s.pressed);
    assert_eq!(s.request, PedalRequest::ForceTeleop);
    assert!(h.query_by_label_contains("PRESSED").is_some());
    h.key_up(eframe::egui::Key::Space);
    h.run();
    assert_eq!(
        h.state().pedal_status().map(|s| s.request),
        Some(PedalRequest::None)
    );
}

#[test]
fn the_supervisor_console_has_no_pedal_and_says_so() {
    let app = app_of(model_of(&session()), Feed::Fixed, Role::Supervisor);
    let mut h = harness(app);
    h.run();
    h.key_down(eframe::egui::Key::Space);
    h.run();
    assert!(h.state().pedal_status().is_none());
    assert!(
        h.query_by_label_contains("read-only: no pedal, no commands published")
            .is_some()
    );
    assert!(
        h.query_by_label("toggle pedal mode (hold/toggle)")
            .is_none()
    );
}

#[test]
fn pausing_the_plots_freezes_them() {
    let app = app_of(model_of(&session()), Feed::Fixed, Role::Operator);
    let mut h = harness(app);
    h.run();
    h.get_by_label("pause").click();
    h.run();
    assert!(h.state().settings.plots_paused);
    h.get_by_label("resume").click();
    h.run();
    assert!(!h.state().settings.plots_paused);
}

#[test]
fn colour_mode_and_camera_presets_are_buttons() {
    let app = app_of(model_of(&session()), Feed::Fixed, Role::Operator);
    let mut h = harness(app);
    h.run();
    h.get_by_label("residual").click();
    h.run();
    assert_eq!(
        h.state().settings.color_mode,
        spirit_console::ui::ColorMode::Residual
    );
    let before = h.state().settings.camera;
    h.get_by_label("top").click();
    h.run();
    assert_ne!(h.state().settings.camera, before);
    assert!(h.state().settings.camera.pitch_rad > 1.5);
}

#[test]
fn every_authority_change_is_cued_once() {
    use spirit_console::cue::{Cue, CuePlayer};
    use std::sync::{Arc, Mutex};
    struct Recorder(Arc<Mutex<Vec<Cue>>>);
    impl CuePlayer for Recorder {
        fn play(&mut self, cue: Cue) {
            self.0.lock().expect("cue log").push(cue);
        }
    }
    let samples = messages(&SyntheticSession {
        duration_s: 3.0,
        failure_s: Some(1.0..2.0),
        ..SyntheticSession::default()
    });
    let model = model_of(&samples);
    let changes = model.pending_cues.len();
    assert_eq!(
        changes, 3,
        "assist at start, teleop at 1 s, assist after 2 s"
    );
    // The recorder stands in for the speaker.
    let played = Arc::new(Mutex::new(Vec::new()));
    let app = app_of(model, Feed::Fixed, Role::Operator)
        .with_cue_player(Some(Box::new(Recorder(Arc::clone(&played)))));
    let mut h = harness(app);
    h.run();
    h.run();
    assert_eq!(
        h.state().cues_played,
        3,
        "each change consumed once, none twice"
    );
    assert_eq!(
        *played.lock().expect("cue log"),
        [Cue::GuidanceOn, Cue::GuidanceOff, Cue::GuidanceOn]
    );
}

/// Replay review: the plots span the whole recording, and a switch in the recording's list is a
/// place to go — clicking it moves the play head there (forward, past what has been played), and
/// an event in the events panel takes it back.
#[test]
fn a_replayed_switch_is_a_click_away_and_so_is_an_event() {
    use spirit_console::command::Command;
    use spirit_console::model::ConsoleModel;
    use spirit_console::source::ReplayPlayer;
    let samples = messages(&SyntheticSession {
        duration_s: 12.0,
        failure_s: Some(8.0..13.0),
        ..SyntheticSession::default()
    });
    let bytes = spirit_console::synthetic::to_mcap(&samples).expect("mcap");
    let player = ReplayPlayer::from_bytes("session.mcap", &bytes).expect("replay");
    let switch = player
        .overview
        .authority
        .as_ref()
        .and_then(|a| a.switches.iter().find(|s| s.new_alpha >= 1.0))
        .cloned()
        .expect("the failure switches guidance off");
    let t0 = player.overview.start_ns;
    let model = ConsoleModel::new(player.robot.clone(), support::twin());
    let mut app = app_of(model, Feed::Replay(player), Role::Supervisor);
    app.push_command(Command::Seek(t0 + 1_000_000_000));
    app.push_command(Command::SetPlaying(false));
    let mut h = harness(app);
    h.run();
    assert!(
        h.query_by_label_contains("plots: the whole recording")
            .is_some()
    );
    let position = |h: &Harness<'static, ConsoleApp>| match &h.state().feed {
        Feed::Replay(p) => p.position_ns,
        _ => panic!("not a replay"),
    };
    assert!(position(&h) < t0 + 2_000_000_000);
    let row = format!("{:>8.3} s  α 0.50 -> 1.00", switch.at_s);
    h.get_by_label_contains(&row).click();
    h.run();
    let at = position(&h);
    let want = t0 + (switch.received_at_s * 1e9) as i64;
    assert!((at - want).abs() <= 1_000, "head at {at}, switch at {want}");
    {
        let m = spirit_console::source::lock(&h.state().model);
        assert_eq!(m.scene.authority.as_ref().map(|a| a.alpha), Some(1.0));
    }
    // The events panel now holds that change; clicking an earlier event goes back to it.
    let (first, label) = {
        let m = spirit_console::source::lock(&h.state().model);
        let e = m
            .events
            .filtered(&spirit_console::model::EventKind::ALL, "")
            .last()
            .cloned()
            .expect("an event");
        let t = (e.stamp_ns - m.t0_ns.unwrap_or(0)) as f64 * 1e-9;
        (e.stamp_ns, format!("{t:>8.3} s  {:<9}", e.kind.label()))
    };
    h.get_all_by_label_contains(&label)
        .next()
        .expect("the event's row")
        .click();
    h.run();
    let back = first + spirit_console::ui::events_panel::SEEK_PAST_EVENT_NS;
    assert_eq!(position(&h), back);
    let m = spirit_console::source::lock(&h.state().model);
    assert!(
        m.events
            .filtered(&spirit_console::model::EventKind::ALL, "")
            .any(|e| e.stamp_ns == first),
        "the event clicked is shown"
    );
}
