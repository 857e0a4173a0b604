//! Time-series plots of paper Fig. 5: tr Σ with β, α, ‖F‖, tool → fixture distance; the last
//! 60 s, pausable, decimated for display (the model keeps every sample).

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use crate::app::Command;
use crate::model::{ConsoleModel, TimeSeries};

/// Display buckets per plot: about one per horizontal pixel pair.
const BUCKETS: usize = 400;

fn line<'a>(name: &str, s: &TimeSeries, shift: f64) -> Line<'a> {
    let pts: Vec<[f64; 2]> = s
        .decimated(BUCKETS)
        .into_iter()
        .map(|[t, v]| [t - shift, v])
        .collect();
    Line::new(name.to_string(), PlotPoints::from(pts))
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
        pu.line(line("tr Σ", &p.metric, now));
        pu.line(line("β", &p.beta, now));
    });
    plot("plot_alpha")
        .include_y(0.0)
        .include_y(1.05)
        .show(ui, |pu| pu.line(line("α", &p.alpha, now)));
    plot("plot_wrench")
        .include_y(0.0)
        .show(ui, |pu| pu.line(line("|F| (N)", &p.wrench_n, now)));
    plot("plot_distance").include_y(0.0).show(ui, |pu| {
        pu.line(line("tool to target (m)", &p.distance_m, now));
        pu.line(line("angle (rad)", &p.angle_rad, now));
    });
}
