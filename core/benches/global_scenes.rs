//! Global registration against whole generated scenes (issue #19), beside Open3D:
//! `cargo bench -p spirit-core --bench global_scenes -- DIR [--cases N]`, then
//! `python3 core/benches/peers.py --global DIR` (or `scripts/bench-peers.sh`, which runs both).
//!
//! Each case: a seeded [`GeneratedScene`] (room, plant or clutter, in turn), one raw 640 × 480
//! noisy depth frame from one of its views as the source (sensor frame, no initial pose), and a
//! 3 m-wide cell of the scene (full height, placed at random so that it holds what the frame
//! sees; the frame's pose inside it is unknown), voxel-downsampled with the mesh's normals and
//! FPFH, as the target (world frame): the twin is prepared once, as the product does. The timed work per frame is
//! what runs per frame: the source's down-sampling, normals and FPFH, matching, the global
//! method and ICP. Voxels alternate 3 and 5 cm. RANSAC runs once per seed (`--seeds 5`): on
//! scenes where a few in a thousand feature matches are right, one run's success is a draw, and
//! a success rate is what compares. Spirit runs in a one- and a two-thread pool;
//! writes every case (raw source, prepared target with normals, truth) as PLY + text and
//! spirit's figures as `global.json` in DIR.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spirit_core::cloud::PointCloud;
use spirit_core::cloud::ply::{PlyFormat, write_cloud};
use spirit_core::eval::registration::quantile;
use spirit_core::features::{Correspondence, match_features};
use spirit_core::lie::{rotation_angle_between, translation_between};
use spirit_core::registration::CloudRole;
use spirit_core::registration::consistency::{
    ConsistencyParams, MatchedClouds, clique_hypotheses, compatibility_graph,
};
use spirit_core::registration::pipeline::{
    Method, PipelineOutput, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use spirit_core::twin::generated::{GeneratedScene, SceneKind};
use spirit_core::twin::{Bvh, DepthCamera, PinholeIntrinsics};

/// Voxel edges (m), in turn per case.
const VOXELS: [f64; 2] = [0.03, 0.05];

/// Width of the scene's cell that is the target (m): a work cell, as a twin covers one.
const CELL_M: f64 = 3.0;

/// A registration within these bounds is a success (the peers script uses the same).
const SUCCESS_DEG: f64 = 5.0;
const SUCCESS_M: f64 = 0.1;

struct Case {
    name: String,
    voxel_m: f64,
    source: PointCloud,
    target: PreparedCloud,
    target_prepare_ms: f64,
    truth: Isometry3<f64>,
}

fn cases(n: usize) -> Vec<Case> {
    let camera = DepthCamera {
        intrinsics: PinholeIntrinsics::from_fov(640, 480, 60f64.to_radians()),
        ..DepthCamera::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1919);
    let mut out = Vec::new();
    let mut k = 0u64;
    while out.len() < n {
        let kind = SceneKind::ALL[(k % 3) as usize];
        let voxel_m = VOXELS[out.len() % VOXELS.len()];
        let scene = GeneratedScene::new(kind, 500 + k).expect("scene");
        let bvh = Bvh::build(&scene.mesh);
        let view = scene.views(1, 600 + k)[0];
        k += 1;
        let frame = camera.capture(&bvh, &view, k).expect("capture");
        // A view of almost nothing (an eye inside an object) is drawn again.
        if frame.len() < 20_000 {
            continue;
        }
        let density = 4.0 / (voxel_m * voxel_m);
        let surface = scene.mesh.sample_surface(density, &mut rng, "world");
        // The scene's cell around what the frame sees: a box `CELL_M` wide (full height) placed at
        // random so that it holds the seen part; the sensor's pose inside it is unknown.
        let seen = frame.transformed(&view, "world").bounds().expect("bounds");
        let cell: [(f64, f64); 2] = [0, 1].map(|a| {
            let (lo, hi) = (seen.0[a], seen.1[a]);
            let slack = (CELL_M - (hi - lo)).max(0.0);
            let start = lo - rng.random_range(0.0..=slack);
            (start, start + CELL_M.max(hi - lo))
        });
        let keep: Vec<usize> = (0..surface.len())
            .filter(|&i| {
                let p = surface.points()[i];
                (0..2).all(|a| p[a] >= cell[a].0 && p[a] <= cell[a].1)
            })
            .collect();
        let surface = surface.select(&keep);
        let params = PipelineParams::for_voxel(voxel_m);
        let mut timings = StageTimings::default();
        let t = Instant::now();
        let target = PreparedCloud::prepare(
            &surface,
            CloudRole::Target,
            &params,
            &Point3::origin(),
            true,
            &mut timings,
        )
        .expect("target");
        let target_prepare_ms = t.elapsed().as_secs_f64() * 1e3;
        out.push(Case {
            name: format!("{}-{k} ({} cm)", kind.name(), voxel_m * 100.0),
            voxel_m,
            source: frame,
            target,
            target_prepare_ms,
            truth: view,
        });
    }
    out
}

fn matrix_text(p: &Isometry3<f64>) -> String {
    let m = p.to_homogeneous();
    (0..4)
        .map(|r| {
            (0..4)
                .map(|c| format!("{:.12}", m[(r, c)]))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

fn export(dir: &Path, cases: &[Case]) {
    std::fs::create_dir_all(dir).expect("mkdir");
    for (k, c) in cases.iter().enumerate() {
        write_cloud(
            &dir.join(format!("global_{k:02}_source.ply")),
            &c.source,
            PlyFormat::BinaryLittleEndian,
        )
        .expect("write");
        write_cloud(
            &dir.join(format!("global_{k:02}_target.ply")),
            &c.target.cloud,
            PlyFormat::BinaryLittleEndian,
        )
        .expect("write");
        std::fs::write(
            dir.join(format!("global_{k:02}_truth.txt")),
            matrix_text(&c.truth),
        )
        .expect("write");
    }
}

/// One frame's work: the source prepared, then matching, the global method and ICP.
fn register_frame(c: &Case, method: Method, seed: u64) -> (f64, Option<PipelineOutput>) {
    let mut params = PipelineParams::for_voxel(c.voxel_m);
    params.ransac.seed = seed;
    let t = Instant::now();
    let mut timings = StageTimings::default();
    let out = PreparedCloud::prepare(
        &c.source,
        CloudRole::Source,
        &params,
        &Point3::origin(),
        true,
        &mut timings,
    )
    .and_then(|source| {
        register_prepared(&source, &c.target, &Isometry3::identity(), method, &params).map(
            |mut o| {
                o.timings.downsample = timings.downsample;
                o.timings.normals = timings.normals;
                o.timings.features += timings.features;
                o
            },
        )
    });
    let ms = t.elapsed().as_secs_f64() * 1e3;
    match out {
        Ok(o) => (ms, Some(o)),
        Err(e) => {
            println!("{} {}: {e}", c.name, method.name());
            (ms, None)
        }
    }
}

/// The case's source prepared as a frame is, and its nearest-feature matches into the target.
fn matched_source(c: &Case) -> Option<(PreparedCloud, Vec<Correspondence>)> {
    let params = PipelineParams::for_voxel(c.voxel_m);
    let source = PreparedCloud::prepare(
        &c.source,
        CloudRole::Source,
        &params,
        &Point3::origin(),
        true,
        &mut StageTimings::default(),
    )
    .ok()?;
    let matches = match_features(
        source.features.as_ref()?,
        c.target.features.as_ref()?,
        false,
    );
    Some((source, matches))
}

/// Indices of the matches that the true pose puts within RANSAC's inlier distance.
fn right_matches(c: &Case, source: &PreparedCloud, matches: &[Correspondence]) -> Vec<usize> {
    let max = PipelineParams::for_voxel(c.voxel_m).ransac.max_distance_m;
    (0..matches.len())
        .filter(|&k| {
            let m = matches[k];
            (c.truth * source.cloud.points()[m.source] - c.target.cloud.points()[m.target]).norm()
                < max
        })
        .collect()
}

/// Close enough to the truth (10°, 0.2 m) for ICP to finish the job.
fn near_truth(pose: &Isometry3<f64>, truth: &Isometry3<f64>) -> bool {
    rotation_angle_between(pose, truth).to_degrees() < 10.0
        && translation_between(pose, truth) < 0.2
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let n = args
        .iter()
        .position(|a| a == "--cases")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(12);
    let reps = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let seeds: u64 = args
        .iter()
        .position(|a| a == "--seeds")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let dir = args
        .iter()
        .find(|a| !a.starts_with("--") && a.parse::<usize>().is_err())
        .map_or_else(|| PathBuf::from("target/peer-scenes"), PathBuf::from);
    let cases = cases(n);
    export(&dir, &cases);
    let mut rows = Vec::new();
    // Per method: successful runs at 1 thread, and runs.
    let mut successes = [(0usize, 0usize); 2];
    for (k, c) in cases.iter().enumerate() {
        let mut row = serde_json::json!({
            "case": k,
            "name": c.name,
            "voxel_m": c.voxel_m,
            "raw_source_points": c.source.len(),
            "target_points": c.target.cloud.len(),
            "target_prepare_ms": c.target_prepare_ms,
        });
        if args.iter().any(|a| a == "--inliers") {
            // How hard the case is: the share of nearest-feature matches that the true pose puts
            // within RANSAC's inlier distance.
            let t = Instant::now();
            let Some((source, matches)) = matched_source(c) else {
                continue;
            };
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let right = right_matches(c, &source, &matches).len();
            row["inlier_ratio_at_truth"] = (right as f64 / matches.len() as f64).into();
            println!(
                "{}: {right} of {} nearest-feature matches are inliers at the truth (source prepared and matched in {ms:.0} ms)",
                c.name,
                matches.len()
            );
        }
        if args.iter().any(|a| a == "--cliques") {
            // Where the truth ranks among the consistency cliques' hypotheses, and how the right
            // matches sit in the graph (diagnostics only: the methods below do not run).
            let Some((source, matches)) = matched_source(c) else {
                continue;
            };
            let clouds = MatchedClouds {
                source: source.cloud.points(),
                source_normals: source.cloud.normals(),
                target: c.target.cloud.points(),
                target_normals: c.target.cloud.normals(),
                target_index: &c.target.index,
                target_occupancy: c.target.occupancy.as_ref(),
            };
            let cp = ConsistencyParams::for_voxel(c.voxel_m);
            let right = right_matches(c, &source, &matches);
            let adj = compatibility_graph(&clouds, &matches, &cp);
            let among: Vec<usize> = right
                .iter()
                .map(|&a| {
                    right
                        .iter()
                        .filter(|&&b| adj[a].binary_search(&(b as u32)).is_ok())
                        .count()
                })
                .collect();
            let mut degrees: Vec<usize> = adj.iter().map(Vec::len).collect();
            degrees.sort_unstable();
            println!(
                "  right matches' edges among themselves {among:?}, degree median {} p90 {} max {}",
                degrees[degrees.len() / 2],
                degrees[degrees.len() * 9 / 10],
                degrees[degrees.len() - 1]
            );
            let t = Instant::now();
            let (hyps, stats) = clique_hypotheses(&clouds, &matches, &cp);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let near: Vec<(usize, usize, f64)> = hyps
                .iter()
                .enumerate()
                .filter(|(_, h)| near_truth(&h.target_from_source, &c.truth))
                .map(|(k, h)| (k, h.clique_size, (h.score.sqrt() * 1000.0).round()))
                .collect();
            println!(
                "{}: {} matches ({} right), {} edges, {} cliques, largest {}, {ms:.0} ms; of {} hypotheses, near the truth (rank, size, rms mm): {near:?}",
                c.name,
                stats.nodes,
                right.len(),
                stats.edges,
                stats.cliques,
                stats.largest_clique,
                hyps.len()
            );
            continue;
        }
        for (m, method) in [Method::RansacIcp, Method::FgrIcp].into_iter().enumerate() {
            let key = method.name().replace('+', "_");
            for threads in [1usize, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("pool");
                // RANSAC's success depends on its draws: one run per seed (after a warm-up),
                // success counted over them. FGR is deterministic: repetitions of one. The time
                // is the median of the runs.
                let seeded: Vec<u64> = if method == Method::RansacIcp {
                    (0..seeds).collect()
                } else {
                    vec![0; reps]
                };
                let runs: Vec<(f64, Option<PipelineOutput>)> = pool.install(|| {
                    register_frame(c, method, 0);
                    seeded
                        .iter()
                        .map(|&seed| register_frame(c, method, seed))
                        .collect()
                });
                let ms = quantile(&runs.iter().map(|r| r.0).collect::<Vec<_>>(), 0.5);
                row[format!("{key}_ms_{threads}")] = ms.into();
                let ok = |o: &PipelineOutput| {
                    rotation_angle_between(&o.result.target_from_source, &c.truth).to_degrees()
                        < SUCCESS_DEG
                        && translation_between(&o.result.target_from_source, &c.truth) < SUCCESS_M
                };
                let good = runs.iter().filter(|r| r.1.as_ref().is_some_and(ok)).count();
                row[format!("{key}_successes_{threads}")] = good.into();
                row[format!("{key}_runs_{threads}")] = runs.len().into();
                if threads == 1 {
                    successes[m].0 += good;
                    successes[m].1 += runs.len();
                }
                let Some(o) = runs.into_iter().find_map(|r| r.1) else {
                    row[format!("{key}_rot_err_deg")] = f64::NAN.into();
                    row[format!("{key}_trans_err_m")] = f64::NAN.into();
                    continue;
                };
                let rot =
                    rotation_angle_between(&o.result.target_from_source, &c.truth).to_degrees();
                let tr = translation_between(&o.result.target_from_source, &c.truth);
                row[format!("{key}_rot_err_deg")] = rot.into();
                row[format!("{key}_trans_err_m")] = tr.into();
                row["source_points"] = o.source_points.into();
                row[format!("{key}_correspondences")] = o.correspondences.into();
                row[format!("{key}_stages_ms")] = serde_json::to_value(o.timings).expect("timings");
            }
        }
        println!(
            "{:<22} src {:>6} → {:>5} tgt {:>6} (prep {:>6.0} ms)  ransac+icp {:>6.1}/{:>6.1} ms {}/{} ok, seed 0 {:>7.2}° {:>6.3} m   fgr+icp {:>6.1}/{:>6.1} ms {:>7.2}° {:>6.3} m",
            c.name,
            c.source.len(),
            row["source_points"],
            c.target.cloud.len(),
            c.target_prepare_ms,
            row["ransac_icp_ms_1"].as_f64().unwrap_or(f64::NAN),
            row["ransac_icp_ms_2"].as_f64().unwrap_or(f64::NAN),
            row["ransac_icp_successes_1"],
            row["ransac_icp_runs_1"],
            row["ransac_icp_rot_err_deg"].as_f64().unwrap_or(f64::NAN),
            row["ransac_icp_trans_err_m"].as_f64().unwrap_or(f64::NAN),
            row["fgr_icp_ms_1"].as_f64().unwrap_or(f64::NAN),
            row["fgr_icp_ms_2"].as_f64().unwrap_or(f64::NAN),
            row["fgr_icp_rot_err_deg"].as_f64().unwrap_or(f64::NAN),
            row["fgr_icp_trans_err_m"].as_f64().unwrap_or(f64::NAN),
        );
        rows.push(row);
    }
    println!(
        "success ({SUCCESS_DEG}°, {SUCCESS_M} m, 1 thread): ransac+icp {}/{} runs ({seeds} seeds × {n} cases), fgr+icp {}/{}",
        successes[0].0, successes[0].1, successes[1].0, successes[1].1
    );
    std::fs::write(
        dir.join("global.json"),
        serde_json::to_string_pretty(&rows).expect("json"),
    )
    .expect("write");
    println!(
        "wrote {} cases and global.json to {}",
        cases.len(),
        dir.display()
    );
}
