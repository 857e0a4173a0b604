//! The header's strip of every robot on the network: name, alive nodes, α with its source and
//! reason (orange when guidance is off, red when the state is refused or stale). On a
//! supervisor's console each robot is a button that shows it ([`Command::WatchRobot`]); an
//! operator's console lists the others and stays on its own.

use std::collections::BTreeSet;
use std::fmt::Write as _;

use eframe::egui;

use crate::command::Command;
use crate::model::ConsoleModel;
use crate::ui::theme;

/// An authority state older than this (ns) is shown with its age: the robot's authority node
/// (or the link to it) is silent.
pub const FLEET_STALE_NS: i64 = 1_000_000_000;

/// Draws the strip for `model` (the robot shown) at `now_ns` (wall clock). With `switchable`,
/// every robot is listed — the one shown selected — and a click on another pushes
/// [`Command::WatchRobot`]; without, only the others are listed, as labels.
pub fn show(
    ui: &mut egui::Ui,
    model: &ConsoleModel,
    now_ns: i64,
    switchable: bool,
    commands: &mut Vec<Command>,
) {
    let names: BTreeSet<&String> = model
        .robots
        .keys()
        .chain(model.fleet.keys())
        .filter(|r| switchable || **r != model.robot)
        .collect();
    if names.is_empty() || (switchable && names.len() == 1 && names.contains(&model.robot)) {
        return;
    }
    ui.label(
        egui::RichText::new(if switchable {
            "robots:"
        } else {
            "also on the network:"
        })
        .color(theme::MUTED),
    );
    for r in names {
        let (mut text, mut colour) = entry(model, r, now_ns);
        if let Some(same) = model.same_name.get(r.as_str()) {
            for (node, n) in same {
                let _ = write!(text, " · {n}× {node}: same name");
            }
            colour = theme::ALARM;
        }
        let text = egui::RichText::new(theme::displayable(&text)).color(colour);
        if switchable {
            let shown = *r == model.robot;
            let response = ui.selectable_label(shown, text).on_hover_text(if shown {
                format!("showing robot {r}")
            } else {
                format!("show robot {r} (its last minute is already plotted)")
            });
            if response.clicked() && !shown {
                commands.push(Command::WatchRobot(r.clone()));
            }
        } else {
            ui.label(text)
                .on_hover_text("an operator console stays on its own robot");
        }
    }
}

/// One robot's text and colour.
fn entry(model: &ConsoleModel, r: &str, now_ns: i64) -> (String, egui::Color32) {
    let nodes = model.robots.get(r).map_or(0, BTreeSet::len);
    match model.fleet.get(r) {
        None => (
            format!("{r} ({nodes} nodes) · no authority state"),
            theme::MUTED,
        ),
        Some(a) => match &a.state {
            Err(e) => (format!("{r} · authority state refused: {e}"), theme::ALARM),
            Ok(s) => {
                let alpha = if s.is_teleop() {
                    "1".to_string()
                } else if (s.alpha - 0.5).abs() < 1e-9 {
                    "½".to_string()
                } else {
                    format!("{:.2}", s.alpha)
                };
                let age_ns = now_ns - a.received_ns;
                let stale = age_ns > FLEET_STALE_NS;
                let text = format!(
                    "{r} ({nodes} nodes) · α {alpha} {} {}{}",
                    s.source.label(),
                    s.reason,
                    if stale {
                        format!(" · {:.1} s old", age_ns as f64 * 1e-9)
                    } else {
                        String::new()
                    }
                );
                let colour = if stale {
                    theme::ALARM
                } else if s.is_teleop() {
                    theme::TELEOP
                } else {
                    theme::MUTED
                };
                (text, colour)
            }
        },
    }
}
