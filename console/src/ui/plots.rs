//! Time-series plots of paper Fig. 5: tr Σ with β, α, ‖F‖, tool → fixture distance; the last
//! 60 s, pausable, decimated for display (the model keeps every sample).

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use crate::command::Command;
use crate::model::{ConsoleModel, TimeSeries};

/// Horizontal pixels per display bucket. Each bucket draws its minimum and maximum, so a noisy
/// series is a zig-zag of two near-vertical segments per bucket; at one bucket per 3 px the band
/// still reads as a band and every spike survives, while a software rasteriser (lavapipe) is
/// spared the thin overlapping blended triangles that dominated its frame (BENCHMARKS.md,
/// issue #14: the plots were half of a 1600×900 frame's cost).
const PX_PER_BUCKET: f32 = 3.0;

/// Buckets for a plot `width_px` wide (at least a few, so a tiny window still draws a line).
fn buckets_for(width_px: f32) -> usize {
    (width_px / PX_PER_BUCKET).clamp(8.0, 1000.0) as usize
}

fn line<'a>(name: &str, s: &TimeSeries, shift: f64, buckets: usize) -> Line<'a> {
    let pts: Vec<[f64; 2]> = s
        .decimated(buckets)
        .into_iter()
        .map(|[t, v]| [t - shift, v])
        .collect();
    // Decimated here already: egui_plot's own banding (on by default in 0.38) merges points
    // less than a pixel apart into a column and joins neighbouring columns with a band whose
    // width it interpolates — on a sparse line (a flat run, then an α step 1 ms wide) that
    // fills a triangle spanning seconds, which the operator would read as guidance half on.
    Line::new(name.to_string(), PlotPoints::from(pts)).allow_band(false)
}

/// Draws the plots; time is seconds before the newest sample.
pub fn show(ui: &mut egui::Ui, model: &ConsoleModel, paused: bool, commands: &mut Vec<Command>) {
    ui.horizontal(|ui| {
        ui.label("plots: last 60 s");
        if ui.button(if paused { "resume" } else { "pause" }).clicked() {
            commands.push(Command::SetPlotsPaused(!paused));
        }
    });
    let p = &model.plots;
    let now = [&p.metric, &p.alpha, &p.wrench_n, &p.distance_m]
        .iter()
        .filter_map(|s| s.last().map(|l| l[0]))
        .fold(0.0, f64::max);
    let height = ((ui.available_height() - 20.0) / 4.0).max(50.0);
    let buckets = buckets_for(ui.available_width() * ui.ctx().pixels_per_point());
    let plot = |id: &str| {
        Plot::new(id.to_string())
            .height(height)
            .legend(Legend::default())
            .include_x(-60.0)
            .include_x(0.0)
            .allow_drag(paused)
            .allow_zoom(paused)
            .allow_scroll(false)
    };
    plot("plot_trace").include_y(0.0).show(ui, |pu| {
        pu.line(line("tr Σ", &p.metric, now, buckets));
        pu.line(line("β", &p.beta, now, buckets));
    });
    plot("plot_alpha")
        .include_y(0.0)
        .include_y(1.05)
        .show(ui, |pu| pu.line(line("α", &p.alpha, now, buckets)));
    plot("plot_wrench")
        .include_y(0.0)
        .show(ui, |pu| pu.line(line("|F| (N)", &p.wrench_n, now, buckets)));
    plot("plot_distance").include_y(0.0).show(ui, |pu| {
        pu.line(line("tool to target (m)", &p.distance_m, now, buckets));
        pu.line(line("angle (rad)", &p.angle_rad, now, buckets));
    });
}

/// A report series as plot points, `buckets` min/max pairs at most (and its ends).
fn recorded(s: &spirit_core::report::Series, buckets: usize) -> Vec<[f64; 2]> {
    s.min_max_bins(buckets)
        .into_iter()
        .map(|(t, v)| [t, v])
        .collect()
}

/// The replay's plots: the whole recording (`spirit_core::report`'s series, read at load) with
/// the play head as a vertical line; a click on a plot, or on a switch in the list below them,
/// seeks there. Time is seconds from the recording's first message.
pub fn show_recording(
    ui: &mut egui::Ui,
    player: &crate::command::TimelineView<'_>,
    commands: &mut Vec<Command>,
) {
    let overview = player.overview;
    let t0_ns = overview.start_ns;
    let span_s = overview.duration_s;
    let head_s = (player.position_ns - t0_ns) as f64 * 1e-9;
    ui.label(format!(
        "plots: the whole recording ({span_s:.1} s); click to jump"
    ));
    let height = ((ui.available_height() - 150.0) / 3.0).max(50.0);
    let buckets = buckets_for(ui.available_width() * ui.ctx().pixels_per_point());
    let s = &overview.series;
    let plot = |id: &str| {
        Plot::new(id.to_string())
            .height(height)
            .legend(Legend::default())
            .include_x(0.0)
            .include_x(span_s.max(1e-3))
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
    };
    let mut seek_to = None;
    let mut jump = |pu: &egui_plot::PlotUi<'_>| {
        if pu.response().clicked()
            && let Some(p) = pu.pointer_coordinate()
        {
            seek_to = Some(p.x);
        }
    };
    // tr Σ spans decades (nominal 1e-5, a failure 1e-1): drawn as log10, labelled as powers.
    let log10 = |pts: Vec<[f64; 2]>| -> Vec<[f64; 2]> {
        pts.into_iter()
            .filter(|p| p[1] > 0.0)
            .map(|[t, v]| [t, v.log10()])
            .collect()
    };
    let trace_plot = plot("recording_trace").y_axis_formatter(|mark, _| {
        // Whole decades only: a mark between two would read as one of them.
        if (mark.value - mark.value.round()).abs() < 1e-9 {
            format!("1e{:.0}", mark.value)
        } else {
            String::new()
        }
    });
    trace_plot.show(ui, |pu| {
        for (i, mode) in spirit_core::task_mode::TaskMode::ALL.iter().enumerate() {
            let pts = log10(recorded(&s.metric_by_mode[i], buckets));
            if !pts.is_empty() {
                pu.points(egui_plot::Points::new(format!("tr Σ {}", mode.name()), pts).radius(1.5));
            }
        }
        pu.points(egui_plot::Points::new("β", log10(recorded(&s.beta, buckets))).radius(1.0));
        pu.vline(egui_plot::VLine::new("", head_s));
        jump(pu);
    });
    plot("recording_alpha")
        .include_y(0.0)
        .include_y(1.05)
        .show(ui, |pu| {
            pu.line(
                Line::new("α", PlotPoints::from(recorded(&s.alpha, buckets))).allow_band(false),
            );
            pu.vline(egui_plot::VLine::new("", head_s));
            jump(pu);
        });
    plot("recording_wrench").include_y(0.0).show(ui, |pu| {
        pu.line(
            Line::new(
                "|F| commanded (N)",
                PlotPoints::from(recorded(&s.commanded_force_n, buckets)),
            )
            .allow_band(false),
        );
        pu.line(
            Line::new(
                "|F| felt (N)",
                PlotPoints::from(recorded(&s.felt_force_n, buckets)),
            )
            .allow_band(false),
        );
        pu.vline(egui_plot::VLine::new("", head_s));
        jump(pu);
    });
    if let Some(authority) = &overview.authority {
        ui.label(format!(
            "α switches in the recording ({}); click to jump",
            authority.switches.len()
        ));
        egui::ScrollArea::vertical()
            .id_salt("recording_switches")
            .auto_shrink([false, false])
            .show(ui, |ui| {
                for sw in &authority.switches {
                    let text = egui::RichText::new(crate::ui::theme::displayable(&format!(
                        "{:>8.3} s  α {:.2} → {:.2}  {} {}",
                        sw.at_s, sw.old_alpha, sw.new_alpha, sw.source, sw.reason
                    )))
                    .monospace();
                    let row = ui.add(egui::Label::new(text).sense(egui::Sense::click()));
                    if row.on_hover_text(sw.detail.as_str()).clicked() {
                        seek_to = Some(sw.received_at_s);
                    }
                }
            });
    }
    if let Some(t) = seek_to {
        commands.push(Command::Seek(t0_ns + (t * 1e9) as i64));
    }
}
