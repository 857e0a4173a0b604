//! The events log, newest first, filtered by kind and text; active input problems on top.

use eframe::egui::{self, RichText};

use super::theme;
use crate::command::Command;
use crate::model::{ConsoleModel, EventKind};

/// How far past an event's stamp a click seeks (ns): the play head runs on receive times, which
/// trail a message's stamp by its delivery, so landing at the stamp would show the moment before
/// the event; 50 ms after it shows it applied, well inside one sensor period.
pub const SEEK_PAST_EVENT_NS: i64 = 50_000_000;

/// Draws the panel; `kinds` and `filter` are the user's filter (edited here). With `seekable` (a
/// replay) a click on an event seeks the recording to it.
pub fn show(
    ui: &mut egui::Ui,
    model: &ConsoleModel,
    kinds: &mut Vec<EventKind>,
    filter: &mut String,
    seekable: bool,
    commands: &mut Vec<Command>,
) {
    for n in model.notices.values() {
        ui.label(
            RichText::new(theme::displayable(&format!("! {} (x{})", n.text, n.count)))
                .strong()
                .color(theme::ALARM),
        );
    }
    ui.horizontal_wrapped(|ui| {
        for k in EventKind::ALL {
            let mut on = kinds.contains(&k);
            if ui.checkbox(&mut on, k.label()).changed() {
                if on {
                    kinds.push(k);
                    kinds.sort();
                } else {
                    kinds.retain(|x| *x != k);
                }
            }
        }
        let label = ui.label("filter:");
        ui.add(egui::TextEdit::singleline(filter).desired_width(120.0))
            .labelled_by(label.id);
    });
    let t0 = model.t0_ns.unwrap_or(0);
    egui::ScrollArea::vertical()
        .id_salt("events")
        .auto_shrink([false, false])
        .show(ui, |ui| {
            for e in model.events.filtered(kinds, filter).take(200) {
                let color = match e.kind {
                    EventKind::Refusal | EventKind::Input => theme::ALARM,
                    EventKind::Authority => theme::TELEOP,
                    _ => theme::MUTED,
                };
                let text = RichText::new(theme::displayable(&format!(
                    "{:>8.3} s  {:<9} {}",
                    (e.stamp_ns - t0) as f64 * 1e-9,
                    e.kind.label(),
                    e.text
                )))
                .monospace()
                .color(color);
                if seekable {
                    // In a replay an event is a place in the recording: a click goes there.
                    let row = ui.add(egui::Label::new(text).sense(egui::Sense::click()));
                    if row.on_hover_text("jump here").clicked() {
                        commands.push(Command::Seek(e.stamp_ns + SEEK_PAST_EVENT_NS));
                    }
                } else {
                    ui.label(text);
                }
            }
        });
}
