//! `spirit eval ablation --plot out.png`: paper Fig. 4 as a PNG — per method, the ID and OOD
//! rotation and translation MSE (log scale), the ID and OOD NLL, and the failure-detection
//! AUROC of tr Σ. Drawn with plotters into an RGB buffer, written with `image`; text in the
//! Ubuntu font egui ships (epaint_default_fonts), so no system font is needed.

use std::path::Path;

use anyhow::{Context as _, anyhow};
use plotters::prelude::*;
use plotters::style::FontStyle;
use spirit_core::eval::ablation::AblationSummary;

const ID: RGBColor = RGBColor(52, 120, 200);
const OOD: RGBColor = RGBColor(225, 120, 40);
const WIDTH: u32 = 1500;
const HEIGHT: u32 = 460;

/// A value for a log axis: non-finite or non-positive values sit on the floor.
fn log_value(v: f64, floor: f64) -> f64 {
    if v.is_finite() && v > floor { v } else { floor }
}

type Panel<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// One panel of grouped bars (ID left, OOD right of each method's slot).
fn bars(
    area: &Panel<'_>,
    title: &str,
    names: &[&str],
    pairs: &[(f64, f64)],
    log: bool,
    y_range: (f64, f64),
) -> anyhow::Result<()> {
    let n = names.len();
    let x = 0.0..n as f64;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title, ("sans-serif", 20))
        .margin(8)
        .x_label_area_size(84)
        .y_label_area_size(64);
    let draw_err = |e: &dyn std::fmt::Display| anyhow!("drawing {title}: {e}");
    let clip = |v: f64| v.clamp(y_range.0, y_range.1);
    if log {
        let mut chart = builder
            .build_cartesian_2d(x, (y_range.0..y_range.1).log_scale())
            .map_err(|e| draw_err(&e))?;
        chart
            .configure_mesh()
            .x_labels(0)
            .disable_x_mesh()
            .y_labels(8)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| draw_err(&e))?;
        for (i, (a, b)) in pairs.iter().enumerate() {
            let x0 = i as f64;
            let (a, b) = (
                clip(log_value(*a, y_range.0)),
                clip(log_value(*b, y_range.0)),
            );
            chart
                .draw_series([
                    Rectangle::new([(x0 + 0.12, y_range.0), (x0 + 0.48, a)], ID.filled()),
                    Rectangle::new([(x0 + 0.52, y_range.0), (x0 + 0.88, b)], OOD.filled()),
                ])
                .map_err(|e| draw_err(&e))?;
        }
        let at = |i: usize| chart.backend_coord(&(i as f64 + 0.5, y_range.0));
        label_methods(area, names, at)?;
    } else {
        let mut chart = builder
            .build_cartesian_2d(x, y_range.0..y_range.1)
            .map_err(|e| draw_err(&e))?;
        chart
            .configure_mesh()
            .x_labels(0)
            .disable_x_mesh()
            .y_labels(8)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| draw_err(&e))?;
        let base = 0.0f64.clamp(y_range.0, y_range.1);
        for (i, (a, b)) in pairs.iter().enumerate() {
            let x0 = i as f64;
            let mut rects = Vec::new();
            if a.is_finite() {
                rects.push(Rectangle::new(
                    [(x0 + 0.12, base), (x0 + 0.48, clip(*a))],
                    ID.filled(),
                ));
            }
            if b.is_finite() {
                rects.push(Rectangle::new(
                    [(x0 + 0.52, base), (x0 + 0.88, clip(*b))],
                    OOD.filled(),
                ));
            }
            chart.draw_series(rects).map_err(|e| draw_err(&e))?;
        }
        let at = |i: usize| chart.backend_coord(&(i as f64 + 0.5, y_range.0));
        label_methods(area, names, at)?;
    }
    Ok(())
}

/// Writes each method's name under its slot, rotated, from the slot's pixel position on the
/// x axis (`at`, in the backend's pixels).
fn label_methods(
    area: &Panel<'_>,
    names: &[&str],
    at: impl Fn(usize) -> (i32, i32),
) -> anyhow::Result<()> {
    let (bx, by) = area.get_base_pixel();
    let style = ("sans-serif", 13)
        .into_font()
        .transform(FontTransform::Rotate90)
        .color(&BLACK);
    for (i, name) in names.iter().enumerate() {
        let (x, y) = at(i);
        area.draw(&Text::new(*name, (x - bx + 6, y - by + 6), style.clone()))
            .map_err(|e| anyhow!("plot labels: {e}"))?;
    }
    Ok(())
}

/// Renders the summaries to `path` (PNG).
pub fn write_plot(path: &Path, summaries: &[AblationSummary]) -> anyhow::Result<()> {
    // Registering twice (a second plot in one process) is harmless.
    let _ = plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    );
    let names: Vec<&str> = summaries.iter().map(|s| s.method).collect();
    let mut buffer = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("plot: {e}"))?;
        let (top, body) = root.split_vertically(34);
        top.draw(&Text::new(
            "spirit eval ablation — blue: ID test views, orange: the same views OOD-corrupted (AUROC: ID vs OOD by tr Σ)",
            (10, 8),
            ("sans-serif", 17).into_font(),
        ))
        .map_err(|e| anyhow!("plot: {e}"))?;
        let panels = body.split_evenly((1, 4));
        let pick = |f: &dyn Fn(&AblationSummary) -> (f64, f64)| -> Vec<(f64, f64)> {
            summaries.iter().map(f).collect()
        };
        bars(
            &panels[0],
            "rotation MSE (rad²)",
            &names,
            &pick(&|s| (s.id_rotation_mse, s.ood_rotation_mse)),
            true,
            (1e-6, 10.0),
        )?;
        bars(
            &panels[1],
            "translation MSE (m²)",
            &names,
            &pick(&|s| (s.id_translation_mse, s.ood_translation_mse)),
            true,
            (1e-6, 10.0),
        )?;
        bars(
            &panels[2],
            "test NLL (clipped to [−40, 60])",
            &names,
            &pick(&|s| (s.id_nll, s.ood_nll)),
            false,
            (-40.0, 60.0),
        )?;
        bars(
            &panels[3],
            "failure detection AUROC",
            &names,
            &pick(&|s| (s.auroc, f64::NAN)),
            false,
            (0.0, 1.0),
        )?;
        root.present().map_err(|e| anyhow!("plot: {e}"))?;
    }
    let image = image::RgbImage::from_raw(WIDTH, HEIGHT, buffer)
        .ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    image
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("writing the plot {}", path.display()))
}
