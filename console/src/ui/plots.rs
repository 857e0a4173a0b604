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
