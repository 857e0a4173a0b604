//! Link health: which nodes are alive, per-topic rates, latencies and refusals.

use eframe::egui::{self, RichText};

use super::theme;
use crate::model::ConsoleModel;

/// Nodes a complete system has (the demo's five).
pub const EXPECTED_NODES: [&str; 5] = ["sim", "sensor", "haptic", "perceive", "authority"];

/// The ROS 2 link this console runs (`--connect … --ros2 FILE`): what it heard and made, and
/// every refusal by topic and cause (a cloud without TF, a sample without attachment, …).
pub fn ros2(ui: &mut egui::Ui, stats: &spirit_core::ros2::link::Ros2LinkStats) {
    let received: u64 = stats.received.values().sum();
    let made: u64 = stats.ingested.values().sum();
    let sent: u64 = stats.published.values().sum();
    ui.label(format!(
        "ROS 2 link: {received} heard, {made} made spirit's, {sent} shown to ROS"
    ));
    if received == 0 && stats.ingested.is_empty() {
        ui.label(RichText::new("ROS 2: nothing heard from the robot yet").color(theme::TELEOP));
    }
    for (cause, n) in stats.ros_refused.iter().chain(&stats.refused) {
        ui.label(RichText::new(format!("ROS 2 refused {n}× {cause}")).color(theme::ALARM));
    }
    if stats.dropped_queue_full > 0 {
        ui.label(
            RichText::new(format!(
                "ROS 2 link queue full: {} dropped",
                stats.dropped_queue_full
            ))
            .color(theme::ALARM),
        );
    }
}

/// Draws the panel; `now_ns` is the console's clock (log time in replays). Without a `live`
/// link, liveliness is unknown (recordings hold no liveliness tokens) and is not shown as DOWN.
pub fn show(ui: &mut egui::Ui, model: &ConsoleModel, now_ns: i64, ingest_dropped: u64, live: bool) {
    if !live {
        ui.label(
            RichText::new("nodes: no live link, liveliness unknown (recordings hold none)")
                .color(theme::MUTED),
        );
    }
    ui.horizontal_wrapped(|ui| {
        if !live {
            return;
        }
        ui.label("nodes:");
        for n in EXPECTED_NODES {
            let alive = model.link.alive.contains(n);
            let (state, color) = if alive {
                ("up", theme::OK)
            } else {
                ("DOWN", theme::ALARM)
            };
            ui.label(RichText::new(format!("{n} {state}")).color(color));
        }
        for n in model
            .link
            .alive
            .iter()
            .filter(|n| !EXPECTED_NODES.contains(&n.as_str()))
        {
            ui.label(RichText::new(format!("{n} up")).color(theme::MUTED));
        }
    });
    if live {
        guidance_and_perception(ui, model, now_ns);
    }
    if ingest_dropped > 0 {
        ui.label(
            RichText::new(format!(
                "console ingest queue full: {ingest_dropped} samples dropped"
            ))
            .color(theme::ALARM),
        );
    }
    ui.label(
        RichText::new("rate (Hz); latency stamp to receipt (ms): last, max over 1 s")
            .small()
            .color(theme::MUTED),
    );
    egui::Grid::new("link_topics")
        .num_columns(5)
        .striped(true)
        .show(ui, |ui| {
            for h in ["topic", "Hz", "ms", "max", "refused"] {
                ui.label(RichText::new(h).strong());
            }
            ui.end_row();
            for (topic, t) in &model.link.topics {
                ui.label(topic);
                ui.label(format!("{:.0}", t.rate_hz(now_ns)));
                ui.label(t.last_latency_ms.map_or("–".into(), |l| format!("{l:.1}")));
                ui.label(format!("{:.1}", t.max_latency_ms));
                let refused = t.rejected_total();
                if refused > 0 {
                    let causes: Vec<String> =
                        t.rejected.iter().map(|(c, n)| format!("{c} {n}")).collect();
                    ui.label(RichText::new(causes.join(", ")).color(theme::ALARM));
                } else {
                    ui.label("0");
                }
                ui.end_row();
            }
        });
}

/// Guidance switches and flicker (from the authority events) and how late perception is: what
/// an operator on a loaded machine needs to see. Live links only (a replay's wall clock is not
/// its log time).
fn guidance_and_perception(ui: &mut egui::Ui, model: &ConsoleModel, now_ns: i64) {
    let sw = &model.switches;
    // Red only for flicker the system caused (late or lost inputs); flicker from Σ, a failed
    // registration, a task change or the pedal is the rule answering a real change.
    let fault_recent = sw
        .last_fault_flicker_ns
        .is_some_and(|t| now_ns.saturating_sub(t) < 60_000_000_000);
    let causes = sw
        .flicker_by_cause
        .iter()
        .map(|(c, n)| format!("{} {n}", c.label()))
        .collect::<Vec<_>>()
        .join(", ");
    let flicker = if causes.is_empty() {
        format!("flicker {}", sw.flicker)
    } else {
        format!("flicker {} ({causes})", sw.flicker)
    };
    ui.label(
        RichText::new(format!(
            "guidance switches: {} in the last minute · {flicker} · stale-estimate fail-safes {}",
            sw.last_minute(now_ns),
            sw.stale_failsafes
        ))
        .color(if fault_recent {
            theme::ALARM
        } else {
            theme::MUTED
        }),
    );
    if let Some(e) = &model.scene.estimate
        && let Some(a) = &model.scene.authority
    {
        // Perception overruns: how old the estimate in use is, against the staleness limit.
        let age_ms = now_ns.saturating_sub(e.input.stamp_ns) as f64 * 1e-6;
        let late = e.latency_ms > 150.0 || a.reason == "stale_estimate";
        ui.label(
            RichText::new(format!(
                "perception: {:.0} ms compute+link, estimate {age_ms:.0} ms old",
                e.latency_ms
            ))
            .color(if late { theme::ALARM } else { theme::MUTED }),
        );
    }
}
