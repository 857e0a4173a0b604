//! The replay timeline: play/pause, speed, scrub.

use eframe::egui::{self, RichText};

use super::theme;
use crate::command::{Command, TimelineView};

/// Draws the timeline of the replay `player` shows.
pub fn show(ui: &mut egui::Ui, player: &TimelineView<'_>, commands: &mut Vec<Command>) {
    let (start, end) = player.span_ns;
    ui.horizontal(|ui| {
        ui.label(RichText::new(format!("replay: {}", player.name)).strong());
        if ui
            .button(if player.playing { "pause" } else { "play" })
            .clicked()
        {
            commands.push(Command::SetPlaying(!player.playing));
        }
        for speed in [0.25, 0.5, 1.0, 2.0, 4.0] {
            if ui
                .selectable_label((player.speed - speed).abs() < 1e-9, format!("{speed}×"))
                .clicked()
            {
                commands.push(Command::SetSpeed(speed));
            }
        }
        let mut t = (player.position_ns - start) as f64 * 1e-9;
        let span = (end - start) as f64 * 1e-9;
        let slider = egui::Slider::new(&mut t, 0.0..=span.max(1e-3))
            .suffix(" s")
            .text(format!("of {span:.1} s"));
        if ui.add(slider).changed() {
            commands.push(Command::Seek(start + (t * 1e9) as i64));
        }
        ui.label(
            RichText::new(format!("{} / {} messages", player.applied, player.len))
                .color(theme::MUTED),
        );
    });
    if let Some(t) = player.truncated {
        ui.label(
            RichText::new(format!(
                "the recording is cut short ({t}): playing what precedes the damage"
            ))
            .color(theme::ALARM),
        );
    }
}
