//! Recording control: start/stop recording every topic to MCAP; shows the file and its size.

use std::path::Path;

use eframe::egui::{self, RichText};

use super::theme;
use crate::command::Command;

/// Draws the control; `recording` is the file being written, if any.
pub fn show(ui: &mut egui::Ui, recording: Option<&Path>, commands: &mut Vec<Command>) {
    ui.horizontal(|ui| match recording {
        Some(path) => {
            let size = std::fs::metadata(path).map_or(0, |m| m.len());
            ui.label(RichText::new("● REC").strong().color(theme::ALARM));
            ui.label(format!("{} — {:.1} MB", path.display(), size as f64 / 1e6));
            if ui.button("stop recording").clicked() {
                commands.push(Command::StopRecording);
            }
        }
        None => {
            if ui.button("start recording").clicked() {
                commands.push(Command::StartRecording);
            }
        }
    });
}
