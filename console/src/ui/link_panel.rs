//! Link health: which nodes are alive, per-topic rates, latencies and refusals.

use eframe::egui::{self, RichText};

use super::theme;
use crate::model::{ConsoleModel, NodeState, TopicState};

/// The ROS 2 link this console runs (`--connect … --ros2 FILE`): the ROS 2 nodes alive in its
/// domain, what it heard and made, and
/// every refusal by topic and cause (a cloud without TF, a sample without attachment, …).
pub fn ros2(
    ui: &mut egui::Ui,
    stats: &spirit_core::ros2::link::Ros2LinkStats,
    nodes: Option<&std::collections::BTreeSet<String>>,
) {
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
    if let Some(nodes) = nodes {
        // The ROS side of the robot, as `ros2 node list` would show it.
        let names: Vec<&str> = nodes.iter().map(String::as_str).collect();
        ui.label(
            RichText::new(if names.is_empty() {
                "ROS 2 nodes: none alive in the domain".to_string()
            } else {
                format!("ROS 2 nodes: {}", names.join(", "))
            })
            .color(theme::MUTED),
        );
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
        // The nodes whose liveliness tokens are there, those that went away, and those the
        // deployment requires: no names are built in (issue #20).
        let nodes = model.link.nodes();
        if nodes.is_empty() {
            ui.label(RichText::new("nodes: none alive on this robot").color(theme::TELEOP));
            return;
        }
        ui.label("nodes:");
        for (n, state) in nodes {
            let (text, color) = match state {
                NodeState::Up => (format!("{n} up"), theme::OK),
                NodeState::Gone { last_seen_ns } => (
                    format!(
                        "{n} GONE {:.0} s",
                        now_ns.saturating_sub(last_seen_ns) as f64 * 1e-9
                    ),
                    theme::ALARM,
                ),
                NodeState::NeverSeen => (format!("{n} NOT SEEN"), theme::ALARM),
            };
            ui.label(RichText::new(text).color(color));
        }
    });
    let missing: Vec<&str> = model.link.missing_topics().collect();
    if live && !missing.is_empty() {
        ui.label(
            RichText::new(format!(
                "the deployment's topics never heard: {}",
                missing.join(", ")
            ))
            .color(theme::ALARM),
        );
    }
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
        RichText::new(
            "rate (Hz); age of the newest message, red when late for the topic's own rhythm \
             (or under the deployment's rate); latency stamp to receipt (ms): last/max over 1 s",
        )
        .small()
        .color(theme::MUTED),
    );
    egui::Grid::new("link_topics")
        .num_columns(5)
        .striped(true)
        .show(ui, |ui| {
            for h in ["topic", "Hz", "age", "ms", "refused"] {
                ui.label(RichText::new(h).strong());
            }
            ui.end_row();
            for (topic, t) in &model.link.topics {
                ui.label(topic);
                let rate = t.rate_hz(now_ns);
                // A replay's clock is its log time: ages and rhythm mean nothing against it. A
                // sample stamped a hair after this frame's clock is 0 ms old, not negative.
                let age_s = t
                    .last_received_ns
                    .filter(|_| live)
                    .map(|r| now_ns.saturating_sub(r).max(0) as f64 * 1e-9);
                let state = live
                    .then(|| model.link.topic_state(topic, now_ns))
                    .flatten();
                let color = match state {
                    Some(s) if !s.is_healthy() => theme::ALARM,
                    _ => ui.visuals().text_color(),
                };
                let rate_text = match state {
                    Some(TopicState::Slow { min_hz, .. }) => format!("{rate:.0} < {min_hz:.0}"),
                    _ => format!("{rate:.0}"),
                };
                ui.label(RichText::new(rate_text).color(color));
                ui.label(
                    RichText::new(age_s.map_or("–".into(), |a| {
                        if a < 1.0 {
                            format!("{:.0} ms", a * 1e3)
                        } else {
                            format!("{a:.1} s")
                        }
                    }))
                    .color(color),
                );
                ui.label(format!(
                    "{}/{:.1}",
                    t.last_latency_ms.map_or("–".into(), |l| format!("{l:.1}")),
                    t.max_latency_ms
                ));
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
