//! [`FramePacer`]: how often the live console redraws, so that a software rasteriser does not
//! starve the robot stack beside it.
//!
//! A live system changes every millisecond (robot state at 1 kHz), so "redraw when something
//! changed" alone would redraw as fast as the adapter can. The pacer caps the frame rate: at a
//! fixed `--max-fps`, or (the default) adaptively, so the console's own CPU time stays within a
//! budget of cores — measured over one-second windows from the process's CPU clock (the embedded
//! system runs in its own process, so this is the GUI's cost alone). When even the lowest frame
//! rate is over budget, it lowers the 3D view's resolution (on a software rasteriser its cost
//! follows its pixels, BENCHMARKS.md), then how many points it draws. Data is ingested and
//! recorded at full rate whatever the frame rate: only drawing is paced.

use std::time::Duration;

use eframe::egui_wgpu::wgpu;

/// Whether presenting a frame waits for the display's vertical blank (`--vsync`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum VsyncChoice {
    /// Off on a software rasteriser, on elsewhere.
    #[default]
    Auto,
    /// Wait for the vertical blank (no tearing; the display's rate caps the frame rate).
    On,
    /// Present at once; the frame pacer alone sets the rate.
    Off,
}

impl VsyncChoice {
    /// The present mode for an adapter. A software rasteriser's "display" (Xvfb, a remote
    /// desktop) has no vertical blank worth waiting for, and waiting in FIFO present there cost
    /// most of each frame (BENCHMARKS.md, issue #14); the pacer already caps the rate, so `Auto`
    /// presents at once there.
    pub fn present_mode(self, cpu_adapter: bool) -> wgpu::PresentMode {
        match (self, cpu_adapter) {
            (Self::On, _) | (Self::Auto, false) => wgpu::PresentMode::AutoVsync,
            (Self::Off, _) | (Self::Auto, true) => wgpu::PresentMode::AutoNoVsync,
        }
    }
}

/// Whether egui anti-aliases its shapes (`--antialias`): feathering gives every edge a ring of
/// thin blended triangles, which a software rasteriser pays for in triangle setup and fill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum AntialiasChoice {
    /// Off on a software rasteriser, on elsewhere.
    #[default]
    Auto,
    /// Feathered edges.
    On,
    /// Hard edges.
    Off,
}

impl AntialiasChoice {
    /// Whether to feather on this adapter.
    pub fn feathering(self, cpu_adapter: bool) -> bool {
        match self {
            Self::On => true,
            Self::Off => false,
            Self::Auto => !cpu_adapter,
        }
    }
}

/// The lowest frame rate the adaptive pacer goes to (frames/s): the authority panel must stay
/// readable.
pub const MIN_FPS: f64 = 4.0;
/// The highest (frames/s): a display's usual rate.
pub const MAX_FPS: f64 = 60.0;
/// The fewest points the adaptive pacer draws when it has to decimate.
pub const MIN_POINT_BUDGET: usize = 20_000;
/// The lowest resolution scale of the 3D view (per axis: a quarter of its pixels), and the step
/// the pacer takes towards it and back.
pub const MIN_RENDER_SCALE: f32 = 0.5;
const RENDER_SCALE_STEP: f32 = 0.25;
/// Length of a measurement window (s).
const WINDOW_S: f64 = 1.0;

/// The frame-rate rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FpsLimit {
    /// At most this many frames per second.
    Fixed(f64),
    /// As many as fit in this many cores of CPU time (the process's own), between [`MIN_FPS`]
    /// and [`MAX_FPS`].
    Adaptive {
        /// CPU budget (cores, e.g. 0.75).
        cpu_budget_cores: f64,
    },
}

impl FpsLimit {
    /// From the command line: `--max-fps` (0 or absent: adaptive) and `--cpu-budget`; errors
    /// name the flag.
    pub fn from_flags(max_fps: Option<f64>, cpu_budget_cores: f64) -> Result<Self, String> {
        if !(cpu_budget_cores.is_finite() && (0.05..=64.0).contains(&cpu_budget_cores)) {
            return Err(format!(
                "--cpu-budget must be a number of cores in 0.05–64, got {cpu_budget_cores}"
            ));
        }
        match max_fps {
            None => Ok(Self::Adaptive { cpu_budget_cores }),
            Some(f) if f.abs() < 1e-12 => Ok(Self::Adaptive { cpu_budget_cores }),
            Some(f) if f.is_finite() && (1.0..=1000.0).contains(&f) => Ok(Self::Fixed(f)),
            Some(f) => Err(format!(
                "--max-fps must lie in 1–1000 frames/s (or 0 for adaptive), got {f}"
            )),
        }
    }
}

/// What the pacer is doing, for the screen and the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PacingStatus {
    /// Frame rate aimed at (frames/s).
    pub target_fps: f64,
    /// Frames drawn per second over the last window.
    pub measured_fps: Option<f64>,
    /// The console's CPU over the last window (cores).
    pub cpu_cores: Option<f64>,
    /// The budget, when adaptive (cores).
    pub budget_cores: Option<f64>,
    /// At most this many points drawn, when the pacer decimates.
    pub point_budget: Option<usize>,
    /// The 3D view's resolution scale per axis (1: full), [`MIN_RENDER_SCALE`]–1.
    pub render_scale: f32,
    /// Frames drawn so far.
    pub frames: u64,
}

/// The frame pacer; feed it every frame's wall and CPU clock.
#[derive(Debug, Clone)]
pub struct FramePacer {
    limit: FpsLimit,
    fps: f64,
    window_start: Option<(f64, Option<f64>, u64)>,
    measured_fps: Option<f64>,
    cpu_cores: Option<f64>,
    point_budget: Option<usize>,
    points_total: usize,
    render_scale: f32,
    render_scale_pinned: bool,
    frames: u64,
    /// CPU time and wall time over the whole run (s), from the first frame.
    first: Option<(f64, f64)>,
    last: Option<(f64, f64)>,
}

impl FramePacer {
    /// A pacer with `limit`; adaptive starts at 30 frames/s.
    pub fn new(limit: FpsLimit) -> Self {
        let fps = match limit {
            FpsLimit::Fixed(f) => f,
            FpsLimit::Adaptive { .. } => 30.0,
        };
        Self {
            limit,
            fps,
            window_start: None,
            measured_fps: None,
            cpu_cores: None,
            point_budget: None,
            points_total: 0,
            render_scale: 1.0,
            render_scale_pinned: false,
            frames: 0,
            first: None,
            last: None,
        }
    }

    /// Holds the 3D view's resolution scale at `scale` (`--render-scale`): the pacer then lowers
    /// only the frame rate and the points.
    pub fn pin_render_scale(&mut self, scale: f32) {
        self.render_scale = scale;
        self.render_scale_pinned = true;
    }

    /// How many points the 3D view has to draw (before any budget).
    pub fn set_points_total(&mut self, n: usize) {
        self.points_total = n;
    }

    /// A frame is being drawn at `wall_s` (any monotonic clock, s) with the process at `cpu_s`
    /// of CPU time (`None`: unknown, then only the frame rate cap applies). Returns the time to
    /// wait before the next frame.
    pub fn frame(&mut self, wall_s: f64, cpu_s: Option<f64>) -> Duration {
        self.frames += 1;
        if let Some(cpu) = cpu_s {
            self.first.get_or_insert((wall_s, cpu));
            self.last = Some((wall_s, cpu));
        }
        let (w0, c0, f0) = *self
            .window_start
            .get_or_insert((wall_s, cpu_s, self.frames));
        let elapsed = wall_s - w0;
        if elapsed >= WINDOW_S {
            let measured = (self.frames - f0) as f64 / elapsed;
            self.measured_fps = Some(measured);
            self.cpu_cores = match (c0, cpu_s) {
                (Some(a), Some(b)) => Some(((b - a) / elapsed).max(0.0)),
                _ => None,
            };
            self.adapt(measured);
            self.window_start = Some((wall_s, cpu_s, self.frames));
        }
        Duration::from_secs_f64(1.0 / self.fps)
    }

    fn adapt(&mut self, measured_fps: f64) {
        let FpsLimit::Adaptive { cpu_budget_cores } = self.limit else {
            return;
        };
        let Some(cpu) = self.cpu_cores else {
            return;
        };
        if cpu > cpu_budget_cores {
            // Over budget: scale the rate actually achieved by how far over, with a margin.
            let base = measured_fps.min(self.fps);
            let next = base * cpu_budget_cores / cpu * 0.9;
            if next < MIN_FPS && self.fps <= MIN_FPS * 1.01 {
                if !self.render_scale_pinned && self.render_scale > MIN_RENDER_SCALE {
                    self.render_scale =
                        (self.render_scale - RENDER_SCALE_STEP).max(MIN_RENDER_SCALE);
                } else if self.points_total > MIN_POINT_BUDGET {
                    let current = self.point_budget.unwrap_or(self.points_total);
                    self.point_budget = Some((current / 2).max(MIN_POINT_BUDGET));
                }
            }
            self.fps = next.clamp(MIN_FPS, MAX_FPS);
        } else if cpu < 0.8 * cpu_budget_cores {
            // Room to spare: give points back first, then resolution, then frames, a step at a
            // time.
            if let Some(b) = self.point_budget {
                let more = b.saturating_mul(2);
                self.point_budget = (more < self.points_total).then_some(more);
            } else if !self.render_scale_pinned && self.render_scale < 1.0 {
                // Only when the finer view would fit: its cost taken as all the CPU scaled by
                // the pixels (an overestimate, since ingest does not scale), so the view does
                // not swap between two resolutions every second.
                let finer = (self.render_scale + RENDER_SCALE_STEP).min(1.0);
                let predicted = cpu * f64::from((finer / self.render_scale).powi(2));
                if predicted < 0.9 * cpu_budget_cores {
                    self.render_scale = finer;
                }
            } else {
                let room = (cpu_budget_cores / cpu.max(1e-3) * 0.9).min(1.25);
                self.fps = (self.fps * room).clamp(MIN_FPS, MAX_FPS);
            }
        }
    }

    /// The 3D view's resolution scale per axis now (1: full).
    pub fn render_scale(&self) -> f32 {
        self.render_scale
    }

    /// The most points to draw now (`None`: all).
    pub fn point_budget(&self) -> Option<usize> {
        self.point_budget
    }

    /// What it is doing.
    pub fn status(&self) -> PacingStatus {
        PacingStatus {
            target_fps: self.fps,
            measured_fps: self.measured_fps,
            cpu_cores: self.cpu_cores,
            budget_cores: match self.limit {
                FpsLimit::Adaptive { cpu_budget_cores } => Some(cpu_budget_cores),
                FpsLimit::Fixed(_) => None,
            },
            point_budget: self.point_budget,
            render_scale: self.render_scale,
            frames: self.frames,
        }
    }

    /// Mean CPU (cores) and frame rate over everything seen so far.
    pub fn overall(&self) -> Option<(f64, f64)> {
        let ((w0, c0), (w1, c1)) = (self.first?, self.last?);
        let wall = w1 - w0;
        (wall > 0.0).then(|| {
            (
                (c1 - c0) / wall,
                self.frames.saturating_sub(1) as f64 / wall,
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vsync_auto_is_off_only_on_a_software_rasteriser() {
        assert_eq!(
            VsyncChoice::Auto.present_mode(true),
            wgpu::PresentMode::AutoNoVsync
        );
        assert_eq!(
            VsyncChoice::Auto.present_mode(false),
            wgpu::PresentMode::AutoVsync
        );
        assert_eq!(
            VsyncChoice::On.present_mode(true),
            wgpu::PresentMode::AutoVsync
        );
        assert_eq!(
            VsyncChoice::Off.present_mode(false),
            wgpu::PresentMode::AutoNoVsync
        );
    }

    /// Drives a pacer for `seconds` with a frame that costs `cpu_per_frame` s of CPU plus
    /// `cpu_idle` cores of background work (ingest), and returns it.
    fn simulate(limit: FpsLimit, seconds: f64, cpu_per_frame: f64, cpu_idle: f64) -> FramePacer {
        let mut p = FramePacer::new(limit);
        let (mut wall, mut cpu) = (0.0, 0.0);
        while wall < seconds {
            let wait = p.frame(wall, Some(cpu)).as_secs_f64();
            // The frame itself takes its CPU time on one core.
            let step = wait.max(cpu_per_frame);
            wall += step;
            cpu += cpu_per_frame + cpu_idle * step;
        }
        p
    }

    #[test]
    fn an_expensive_frame_is_paced_down_to_the_cpu_budget() {
        // 60 ms of CPU per frame: 30 frames/s would be 1.8 cores.
        let p = simulate(
            FpsLimit::Adaptive {
                cpu_budget_cores: 0.75,
            },
            30.0,
            0.060,
            0.02,
        );
        let s = p.status();
        let cpu = s.cpu_cores.expect("measured");
        assert!(cpu <= 0.75 * 1.05, "CPU {cpu} cores over the 0.75 budget");
        assert!(
            cpu >= 0.5,
            "CPU {cpu}: the pacer should use its budget, not idle"
        );
        assert!((MIN_FPS..=MAX_FPS).contains(&s.target_fps));
        assert_eq!(s.point_budget, None, "frames alone were enough");
    }

    #[test]
    fn a_cheap_frame_runs_at_the_display_rate() {
        let p = simulate(
            FpsLimit::Adaptive {
                cpu_budget_cores: 0.75,
            },
            30.0,
            0.002,
            0.0,
        );
        assert!((p.status().target_fps - MAX_FPS).abs() < 1e-9);
    }

    #[test]
    fn over_budget_at_the_lowest_rate_decimates_points_and_gives_them_back() {
        // 400 ms per frame: even 4 frames/s is 1.6 cores.
        let mut p = FramePacer::new(FpsLimit::Adaptive {
            cpu_budget_cores: 0.75,
        });
        p.set_points_total(200_000);
        let (mut wall, mut cpu) = (0.0, 0.0);
        let mut cost = 0.4;
        let mut decimated = false;
        while wall < 60.0 {
            let wait = p.frame(wall, Some(cpu)).as_secs_f64();
            // The frame's cost falls with the points drawn.
            if let Some(b) = p.point_budget() {
                decimated = true;
                cost = 0.4 * b as f64 / 200_000.0;
            }
            let step = wait.max(cost);
            wall += step;
            cpu += cost;
        }
        assert!(decimated, "the pacer lowered the points drawn");
        let b = p.point_budget().unwrap_or(200_000);
        assert!((MIN_POINT_BUDGET..200_000).contains(&b), "budget {b}");
        // Now the frames get cheap: the points come back.
        for _ in 0..200 {
            let wait = p.frame(wall, Some(cpu)).as_secs_f64();
            wall += wait;
            cpu += 0.001;
        }
        assert_eq!(p.point_budget(), None, "all points drawn again");
    }

    #[test]
    fn over_budget_at_the_lowest_rate_lowers_resolution_before_points_and_holds_it() {
        // A frame whose cost follows the 3D view's pixels: 300 ms at full resolution, plus 0.1
        // cores of ingest. At 4 frames/s that is 1.3 cores; at half scale 0.4.
        let mut p = FramePacer::new(FpsLimit::Adaptive {
            cpu_budget_cores: 0.75,
        });
        p.set_points_total(200_000);
        let (mut wall, mut cpu) = (0.0, 0.0);
        let mut scales = Vec::new();
        while wall < 60.0 {
            let wait = p.frame(wall, Some(cpu)).as_secs_f64();
            let cost = 0.3 * f64::from(p.render_scale().powi(2));
            let step = wait.max(cost);
            wall += step;
            cpu += cost + 0.1 * step;
            scales.push(p.render_scale());
        }
        assert!(
            (p.render_scale() - MIN_RENDER_SCALE).abs() < 1e-6,
            "resolution lowered: {}",
            p.render_scale()
        );
        assert_eq!(
            p.point_budget(),
            None,
            "points kept while resolution was enough"
        );
        let cores = p.status().cpu_cores.expect("measured");
        assert!(cores <= 0.75, "CPU {cores} over budget at half scale");
        // Settled: the last 30 s at one scale, no swapping back and forth.
        let tail = &scales[scales.len() / 2..];
        assert!(
            tail.iter().all(|s| (s - MIN_RENDER_SCALE).abs() < 1e-6),
            "{tail:?}"
        );
        // Cheap frames: full resolution comes back.
        for _ in 0..400 {
            let wait = p.frame(wall, Some(cpu)).as_secs_f64();
            wall += wait;
            cpu += 0.001;
        }
        assert!(
            (p.render_scale() - 1.0).abs() < 1e-6,
            "{}",
            p.render_scale()
        );
    }

    #[test]
    fn a_fixed_cap_is_kept_and_bad_flags_are_refused() {
        let p = simulate(FpsLimit::Fixed(12.0), 5.0, 0.001, 0.0);
        let s = p.status();
        assert!((s.measured_fps.expect("measured") - 12.0).abs() < 0.6);
        assert!(FpsLimit::from_flags(Some(f64::NAN), 0.75).is_err());
        assert!(FpsLimit::from_flags(Some(-1.0), 0.75).is_err());
        let e = FpsLimit::from_flags(None, 0.0).expect_err("zero budget");
        assert!(e.contains("--cpu-budget"), "{e}");
        assert_eq!(
            FpsLimit::from_flags(Some(0.0), 0.5),
            Ok(FpsLimit::Adaptive {
                cpu_budget_cores: 0.5
            })
        );
    }
}
