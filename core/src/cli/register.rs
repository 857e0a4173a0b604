//! `spirit register`.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use nalgebra::Isometry3;
use spirit_core::cloud::ply::read_cloud;
use spirit_core::registration::pipeline::{Method, PipelineParams, register};

use super::matrix_file::read_rigid_transform;
use super::row_major;

/// Register SOURCE onto TARGET and print `target_from_source`, quality, covariance and timings.
#[derive(Debug, clap::Args)]
#[allow(
    clippy::struct_excessive_bools,
    reason = "each bool is an independent command-line switch"
)]
pub struct RegisterArgs {
    /// Source cloud (PLY), e.g. the sensor cloud in the sensor frame.
    #[arg(long, value_name = "S.ply")]
    source: PathBuf,
    /// Target cloud (PLY), e.g. a twin partition. Its normals are used if present.
    #[arg(long, value_name = "T.ply")]
    target: PathBuf,
    /// Initial target_from_source for the ICP methods: 16 numbers, row-major 4×4.
    #[arg(long, value_name = "FILE")]
    init: Option<PathBuf>,
    /// Registration method.
    #[arg(long, value_enum)]
    method: Method,
    /// Voxel size for down-sampling (m); other distances default to multiples of it.
    #[arg(long, default_value_t = 0.05)]
    voxel: f64,
    /// Normal estimation radius (m) [default: 2 × voxel].
    #[arg(long)]
    normal_radius: Option<f64>,
    /// Normal estimation neighbours.
    #[arg(long, default_value_t = 30)]
    normal_max_nn: usize,
    /// FPFH radius (m) [default: 5 × voxel].
    #[arg(long)]
    fpfh_radius: Option<f64>,
    /// FPFH neighbours.
    #[arg(long, default_value_t = 100)]
    fpfh_max_nn: usize,
    /// RANSAC inlier distance (m) [default: 1.5 × voxel].
    #[arg(long)]
    ransac_distance: Option<f64>,
    /// RANSAC sample budget.
    #[arg(long, default_value_t = 100_000)]
    ransac_iterations: usize,
    /// RANSAC confidence for early termination.
    #[arg(long, default_value_t = 0.999)]
    ransac_confidence: f64,
    /// RANSAC runner-up hypotheses that ransac+icp also refines (the best refinement wins).
    #[arg(long, default_value_t = 4)]
    ransac_alternatives: usize,
    /// Keep only mutual nearest feature matches for RANSAC.
    #[arg(long)]
    mutual_filter: bool,
    /// ransac+icp without the hypotheses from cliques of mutually consistent matches
    /// (RANSAC's alone, as before issue #19).
    #[arg(long)]
    no_cliques: bool,
    /// Disable FGR's cross-check (mutual filter) of feature matches.
    #[arg(long)]
    fgr_no_crosscheck: bool,
    /// FGR's tuple test also accepts edges whose lengths agree to this many metres, and needs
    /// edges at least this long (m) [default: 1 × voxel; 0 is Open3D's ratio-only test].
    #[arg(long)]
    fgr_tuple_tolerance: Option<f64>,
    /// ICP correspondence distance (m) [default: 2 × voxel].
    #[arg(long)]
    icp_distance: Option<f64>,
    /// ICP iteration budget.
    #[arg(long, default_value_t = 30)]
    icp_iterations: usize,
    /// Seed for RANSAC and FGR sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

impl RegisterArgs {
    fn params(&self) -> PipelineParams {
        let mut p = PipelineParams::for_voxel(self.voxel);
        if let Some(r) = self.normal_radius {
            p.normals.radius_m = r;
        }
        p.normals.max_nn = self.normal_max_nn;
        if let Some(r) = self.fpfh_radius {
            p.fpfh.radius_m = r;
        }
        p.fpfh.max_nn = self.fpfh_max_nn;
        if let Some(d) = self.ransac_distance {
            p.ransac.max_distance_m = d;
        }
        p.ransac.max_iterations = self.ransac_iterations;
        p.ransac.confidence = self.ransac_confidence;
        p.ransac.seed = self.seed;
        p.ransac.alternatives = self.ransac_alternatives;
        p.fgr.seed = self.seed;
        p.mutual_filter = self.mutual_filter;
        if self.no_cliques {
            p.consistency = None;
        }
        p.fgr.crosscheck = !self.fgr_no_crosscheck;
        if let Some(t) = self.fgr_tuple_tolerance {
            p.fgr.tuple_tolerance_m = t;
        }
        if let Some(d) = self.icp_distance {
            p.icp_max_correspondence_m = d;
        }
        p.icp_max_iterations = self.icp_iterations;
        p
    }
}

/// Runs `spirit register`.
pub fn run(args: &RegisterArgs) -> anyhow::Result<()> {
    if !(args.voxel.is_finite() && args.voxel > 0.0) {
        bail!(
            "--voxel must be a positive number of metres, got {}",
            args.voxel
        );
    }
    let init = match &args.init {
        Some(path) if !args.method.is_local() => {
            bail!(
                "--init {} is only used by icp-point and icp-plane; {} is a global method",
                path.display(),
                args.method.name()
            )
        }
        Some(path) => read_rigid_transform(path)?,
        None => Isometry3::identity(),
    };
    let source = read_cloud(&args.source, "source")
        .with_context(|| format!("reading --source {}", args.source.display()))?;
    let target = read_cloud(&args.target, "target")
        .with_context(|| format!("reading --target {}", args.target.display()))?;
    let out =
        register(&source, &target, &init, args.method, &args.params()).with_context(|| {
            format!(
                "registering {} onto {} with {}",
                args.source.display(),
                args.target.display(),
                args.method.name()
            )
        })?;
    let r = &out.result;
    if args.json {
        let json = serde_json::json!({
            "method": args.method.name(),
            "target_from_source": row_major(&r.target_from_source),
            "fitness": r.fitness,
            "inlier_rmse_m": r.inlier_rmse_m,
            "iterations": r.iterations,
            "termination": r.termination,
            "covariance": r.covariance.map(|c| c.to_row_major().to_vec()),
            "timing_ms": out.timings,
            "source_points": out.source_points,
            "target_points": out.target_points,
            "correspondences": out.correspondences,
            "non_finite_dropped": { "source": out.source_non_finite_dropped, "target": out.target_non_finite_dropped },
        });
        println!("{json}");
        return Ok(());
    }
    println!("method            {}", args.method.name());
    println!("target_from_source (row-major 4×4):");
    for row in row_major(&r.target_from_source).chunks(4) {
        println!(
            "  {:>12.6} {:>12.6} {:>12.6} {:>12.6}",
            row[0], row[1], row[2], row[3]
        );
    }
    println!("fitness           {:.4}", r.fitness);
    println!("inlier_rmse_m     {:.5}", r.inlier_rmse_m);
    println!("iterations        {} ({:?})", r.iterations, r.termination);
    println!(
        "points            source {} / target {} after down-sampling; {} correspondences",
        out.source_points, out.target_points, out.correspondences
    );
    if out.source_non_finite_dropped + out.target_non_finite_dropped > 0 {
        println!(
            "non-finite points dropped: source {}, target {}",
            out.source_non_finite_dropped, out.target_non_finite_dropped
        );
    }
    match &r.covariance {
        Some(c) => {
            println!("covariance [δt (m); δω (rad)], tr = {:.3e}:", c.trace());
            for row in c.to_row_major().chunks(6) {
                println!(
                    "  {}",
                    row.iter()
                        .map(|v| format!("{v:>11.3e}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
        }
        None => println!("covariance        (not formed: too few inliers)"),
    }
    let t = out.timings;
    println!(
        "timing_ms         downsample {:.1}  normals {:.1}  features {:.1}  global {:.1}  refine {:.1}  total {:.1}",
        t.downsample, t.normals, t.features, t.global, t.refine, t.total
    );
    Ok(())
}
