//! The authority panel: α large and unmistakable (colour *and* shape), its source and reason,
//! tr Σ against β on a bar, the task mode, and what the pedal is doing.

use eframe::egui::{self, Color32, RichText, Sense, Stroke, vec2};

use super::theme;
use crate::command::{Command, PedalView};
use crate::model::ConsoleModel;
use spirit_core::authority::GuidancePhase;

/// Draws the panel.
pub fn show(
    ui: &mut egui::Ui,
    model: &ConsoleModel,
    pedal: &PedalView,
    commands: &mut Vec<Command>,
) {
    let a = model.scene.authority.as_ref();
    let teleop = a.is_none_or(crate::model::AuthorityView::is_teleop);
    let phase = a.and_then(|a| a.phase);
    let (color, title, alpha) = match a {
        None => (theme::ALARM, "NO AUTHORITY STATE", "α = ?".to_string()),
        Some(_) if teleop && phase == Some(GuidancePhase::Dwelling) => (
            theme::TELEOP,
            "TELEOP — guidance returning",
            "α = 1".to_string(),
        ),
        Some(_) if teleop => (theme::TELEOP, "TELEOP — guidance off", "α = 1".to_string()),
        Some(v) if phase == Some(GuidancePhase::Ramping) => (
            theme::ASSIST,
            "ASSIST — guidance ramping on",
            format!("α = {:.2} → ½", v.alpha),
        ),
        Some(_) => (theme::ASSIST, "ASSIST — guidance on", "α = ½".to_string()),
    };
    ui.horizontal(|ui| {
        let (rect, _) = ui.allocate_exact_size(vec2(44.0, 44.0), Sense::hover());
        let p = ui.painter();
        if teleop {
            // Teleop: a square badge.
            p.rect_filled(rect.shrink(4.0), 2.0, color);
        } else {
            // Assist: a round badge.
            p.circle_filled(rect.center(), 18.0, color);
        }
        ui.vertical(|ui| {
            ui.label(RichText::new(alpha).size(30.0).strong().color(color));
            ui.label(RichText::new(title).size(16.0).strong().color(color));
        });
    });
    let Some(a) = a else {
        ui.label("waiting for authority/state from the authority node");
        return;
    };
    egui::Grid::new("authority").num_columns(2).show(ui, |ui| {
        ui.label("source");
        ui.label(RichText::new(a.source.label()).strong());
        ui.end_row();
        ui.label("reason");
        ui.add(
            egui::Label::new(theme::displayable(&if a.reason_detail.is_empty() {
                a.reason.clone()
            } else {
                format!("{}: {}", a.reason, a.reason_detail)
            }))
            .wrap(),
        );
        ui.end_row();
        ui.label("task mode");
        ui.label(a.mode.map_or("none".to_string(), |m| m.to_string()));
        ui.end_row();
        ui.label("tr Σ / β");
        if a.metric.is_finite() && a.beta.is_finite() && a.beta > 0.0 {
            ui.label(format!("{:.3e} / {:.3e}", a.metric, a.beta));
        } else {
            ui.label(RichText::new("no valid estimate").color(theme::ALARM));
        }
        ui.end_row();
    });
    confidence_bar(ui, a.metric, a.beta);
    if let Some(e) = &model.scene.estimate {
        ui.label(
            RichText::new(format!(
                "estimate: {} · {:.1} ms after its cloud",
                e.method, e.latency_ms
            ))
            .color(theme::MUTED),
        );
    }
    if !a.refused.is_empty() {
        ui.label(
            RichText::new(theme::displayable(&format!(
                "force-assist refused: {}",
                a.refused
            )))
            .strong()
            .color(theme::ALARM),
        );
    }
    ui.separator();
    pedal_section(ui, pedal, commands);
}

/// tr Σ on a bar whose right end is 2β; the β mark is a vertical line.
fn confidence_bar(ui: &mut egui::Ui, metric: f64, beta: f64) {
    let (rect, _) =
        ui.allocate_exact_size(vec2(ui.available_width().min(320.0), 16.0), Sense::hover());
    let p = ui.painter();
    p.rect_filled(rect, 3.0, Color32::from_gray(50));
    if metric.is_finite() && beta.is_finite() && beta > 0.0 {
        let f = (metric / (2.0 * beta)).clamp(0.0, 1.0) as f32;
        let fill = if metric > beta {
            theme::TELEOP
        } else {
            theme::ASSIST
        };
        let mut bar = rect;
        bar.set_width(rect.width() * f);
        p.rect_filled(bar, 3.0, fill);
        let x = rect.left() + rect.width() * 0.5;
        p.line_segment(
            [
                egui::pos2(x, rect.top() - 2.0),
                egui::pos2(x, rect.bottom() + 2.0),
            ],
            Stroke::new(2.0, Color32::WHITE),
        );
    }
}

fn pedal_section(ui: &mut egui::Ui, pedal: &PedalView, commands: &mut Vec<Command>) {
    match pedal {
        PedalView::ReadOnly => {
            ui.label(
                RichText::new("SUPERVISOR — read-only: no pedal, no commands published")
                    .strong()
                    .color(theme::MUTED),
            );
        }
        PedalView::Replay => {
            ui.label(RichText::new("REPLAY — nothing live: no pedal").color(theme::MUTED));
        }
        PedalView::NoInput => {
            ui.label(
                RichText::new("OPERATOR without a pedal input: override unavailable")
                    .strong()
                    .color(theme::ALARM),
            );
        }
        PedalView::Operator { status, mode_label } => {
            ui.horizontal(|ui| {
                ui.label("pedal");
                let (text, color) = if status.pressed {
                    ("PRESSED", theme::TELEOP)
                } else {
                    ("released", theme::MUTED)
                };
                ui.label(RichText::new(text).strong().color(color));
                ui.label(format!("({mode_label}) requests {:?}", status.request));
            });
            ui.label(RichText::new(format!("input: {}", status.input)).color(theme::MUTED));
            if let Some(e) = &status.error {
                ui.label(RichText::new(format!("pedal input failed: {e}")).color(theme::ALARM));
            }
            if ui.button("toggle pedal mode (hold/toggle)").clicked() {
                commands.push(Command::TogglePedalMode);
            }
        }
    }
}
