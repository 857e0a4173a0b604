//! `spirit report`'s figure: one session over time in three panels sharing the time axis — α
//! with the declared failure windows shaded, the authority's metric (tr Σ) per mode against β
//! (log scale), and the commanded and felt force (paper Fig. 5's view of a session). Drawn with
//! plotters into an RGB buffer like `eval ablation --plot`, encoded as PNG bytes for the page.

use anyhow::anyhow;
use plotters::prelude::*;
use plotters::style::FontStyle;
use spirit_core::report::{Series, SessionReport};
use spirit_core::sim::FailureKind;

const WIDTH: u32 = 1400;
const HEIGHT: u32 = 900;
/// Samples per panel after min/max binning: two per horizontal pixel at most.
const BINS: usize = WIDTH as usize;

const NOISE: RGBColor = RGBColor(230, 80, 60);
const DEAD: RGBColor = RGBColor(140, 80, 200);
const ALPHA: RGBColor = RGBColor(30, 30, 30);
const BETA: RGBColor = RGBColor(200, 40, 40);
const COMMANDED: RGBColor = RGBColor(52, 120, 200);
const FELT: RGBColor = RGBColor(225, 120, 40);
/// The four modes' colours, in `TaskMode::ALL` order.
const MODES: [RGBColor; 4] = [
    RGBColor(40, 150, 90),
    RGBColor(52, 120, 200),
    RGBColor(200, 140, 20),
    RGBColor(150, 60, 160),
];

type Panel<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// The session's timeline as PNG bytes.
pub fn timeline_png(report: &SessionReport) -> anyhow::Result<Vec<u8>> {
    // Registering twice (a second plot in one process) is harmless.
    let _ = plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    );
    let t1 = report.duration_s.max(1e-3);
    let windows: Vec<(f64, f64, FailureKind)> = report
        .failures
        .iter()
        .flat_map(|f| &f.windows)
        .map(|w| (w.onset_s, w.onset_s + w.duration_s, w.kind))
        .collect();
    let mut buffer = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err("the page", &e))?;
        let panels = root.split_evenly((3, 1));
        let s = &report.series;

        // α.
        let mut chart = panel_chart(&panels[0], "α (½: guidance on, 1: teleoperation); shaded: failures injected (red noise burst, violet dead sensor)")
            .build_cartesian_2d(0.0..t1, 0.4..1.05)
            .map_err(|e| draw_err("α", &e))?;
        chart
            .configure_mesh()
            .y_desc("α")
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| draw_err("α", &e))?;
        shade(&mut chart, &windows, 0.4, 1.05).map_err(|e| draw_err("α", &e))?;
        chart
            .draw_series(LineSeries::new(
                s.alpha.min_max_bins(BINS),
                ALPHA.stroke_width(1),
            ))
            .map_err(|e| draw_err("α", &e))?;

        // tr Σ per mode, log scale, with β.
        let (lo, hi) = metric_range(&s.metric_by_mode, &s.beta);
        let mut chart = panel_chart(
            &panels[1],
            "tr Σ (the authority's metric) per mode, log scale; red: β of the active mode",
        )
        .build_cartesian_2d(0.0..t1, (lo..hi).log_scale())
        .map_err(|e| draw_err("tr Σ", &e))?;
        chart
            .configure_mesh()
            .y_desc("tr Σ")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| draw_err("tr Σ", &e))?;
        shade(&mut chart, &windows, lo, hi).map_err(|e| draw_err("tr Σ", &e))?;
        let clamp = |p: (f64, f64)| (p.0, p.1.clamp(lo, hi));
        for (i, series) in s.metric_by_mode.iter().enumerate() {
            let mode = spirit_core::task_mode::TaskMode::ALL[i];
            let colour = MODES[i];
            chart
                .draw_series(
                    series
                        .min_max_bins(BINS)
                        .into_iter()
                        .map(|p| Circle::new(clamp(p), 1, colour.filled())),
                )
                .map_err(|e| draw_err("tr Σ", &e))?
                .label(mode.name())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
        }
        chart
            .draw_series(
                s.beta
                    .min_max_bins(BINS)
                    .into_iter()
                    .map(|p| Circle::new(clamp(p), 1, BETA.filled())),
            )
            .map_err(|e| draw_err("β", &e))?
            .label("β")
            .legend(|(x, y)| Circle::new((x + 8, y), 4, BETA.filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| draw_err("the legend", &e))?;

        // Force.
        let f_max = [s.commanded_force_n.max(), s.felt_force_n.max()]
            .into_iter()
            .flatten()
            .fold(1.0, f64::max)
            * 1.05;
        let mut chart = panel_chart(&panels[2], "|F| (N): blue commanded to the robot (cmd/wrench), orange felt by the operator (haptic/feedback)")
            .build_cartesian_2d(0.0..t1, 0.0..f_max)
            .map_err(|e| draw_err("force", &e))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("|F| (N)")
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| draw_err("force", &e))?;
        shade(&mut chart, &windows, 0.0, f_max).map_err(|e| draw_err("force", &e))?;
        for (series, colour) in [(&s.felt_force_n, FELT), (&s.commanded_force_n, COMMANDED)] {
            chart
                .draw_series(LineSeries::new(
                    series.min_max_bins(BINS),
                    colour.stroke_width(1),
                ))
                .map_err(|e| draw_err("force", &e))?;
        }
        root.present().map_err(|e| draw_err("the page", &e))?;
    }
    let image = image::RgbImage::from_raw(WIDTH, HEIGHT, buffer)
        .ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| anyhow!("encoding the plot: {e}"))?;
    Ok(png)
}

fn draw_err(what: &str, e: &dyn std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing {what}: {e}")
}

fn panel_chart<'a, 'b>(
    area: &'a Panel<'b>,
    title: &'a str,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title, ("sans-serif", 17))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64);
    builder
}

/// Shades each failure window from `lo` to `hi`.
fn shade<X, Y>(
    chart: &mut ChartContext<'_, BitMapBackend<'_>, Cartesian2d<X, Y>>,
    windows: &[(f64, f64, FailureKind)],
    lo: f64,
    hi: f64,
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart.draw_series(windows.iter().map(|&(a, b, kind)| {
        let colour = match kind {
            FailureKind::NoiseBurst => NOISE,
            FailureKind::DeadSensor => DEAD,
        };
        Rectangle::new([(a, lo), (b, hi)], colour.mix(0.18).filled())
    }))?;
    Ok(())
}

/// The log axis's range: the metric's and β's positive values, a decade of room, within
/// [1e-9, 1e4].
fn metric_range(by_mode: &[Series; 4], beta: &Series) -> (f64, f64) {
    let values = by_mode
        .iter()
        .chain(std::iter::once(beta))
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo.is_finite() && hi > 0.0) {
        return (1e-6, 1.0);
    }
    ((lo / 3.0).max(1e-9), (hi * 3.0).min(1e4).max(lo * 10.0))
}
