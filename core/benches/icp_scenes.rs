//! Point-to-plane ICP on generated scenes unlike the mock-up (issue #19), beside Open3D and
//! small_gicp: `cargo bench -p spirit-core --bench icp_scenes -- DIR [--cases N]`, then
//! `python3 core/benches/peers.py --scenes DIR` (or `scripts/bench-peers.sh`, which runs both).
//!
//! Each case: a seeded [`GeneratedScene`] (room, plant or clutter, in turn), a 640 × 480 depth
//! frame from one of its views (noisy, voxel-downsampled at 1.5–6 cm so sources span ~2k–50k
//! points), the scene's surface sampled and downsampled at the same voxel and cropped to 0.5 m
//! around what the frame sees (with the surfaces' normals) as the target, and a start 10° /
//! 0.15 m off the truth. Spirit runs in a one-thread and a two-thread pool; the target's tree
//! is timed apart (Open3D builds one inside every `registration_icp` call; spirit and small_gicp
//! keep theirs). Writes every case as PLY + text for the peers and spirit's figures as
//! `spirit.json` in DIR.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use spirit_core::cloud::ply::{PlyFormat, write_cloud};
use spirit_core::cloud::{PointCloud, SpatialIndex, voxel_downsample};
use spirit_core::eval::registration::{perturbed_init, quantile};
use spirit_core::lie::{rotation_angle_between, translation_between};
use spirit_core::registration::{IcpParams, IcpVariant, icp};
use spirit_core::twin::generated::{GeneratedScene, SceneKind};
use spirit_core::twin::{Bvh, DepthCamera, PinholeIntrinsics};

/// Voxel edges (m), in turn per case.
const VOXELS: [f64; 4] = [0.015, 0.025, 0.04, 0.06];

struct Case {
    name: String,
    source: Vec<Point3<f64>>,
    target: PointCloud,
    index: SpatialIndex,
    init: Isometry3<f64>,
    truth: Isometry3<f64>,
}

fn cases(n: usize) -> Vec<Case> {
    let camera = DepthCamera {
        intrinsics: PinholeIntrinsics::from_fov(640, 480, 60f64.to_radians()),
        ..DepthCamera::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let mut out = Vec::new();
    let mut k = 0u64;
    while out.len() < n {
        let kind = SceneKind::ALL[(k % 3) as usize];
        let voxel = VOXELS[out.len() % VOXELS.len()];
        let scene = GeneratedScene::new(kind, 100 + k).expect("scene");
        let bvh = Bvh::build(&scene.mesh);
        let view = scene.views(1, 200 + k)[0];
        k += 1;
        let frame = camera.capture(&bvh, &view, k).expect("capture");
        let source = voxel_downsample(&frame, voxel).expect("voxel");
        if source.len() < 1500 {
            continue; // a view of almost nothing: drawn again
        }
        let density = 4.0 / (voxel * voxel);
        let surface = scene.mesh.sample_surface(density, &mut rng, "world");
        let surface = voxel_downsample(&surface, voxel).expect("voxel");
        let seen = source.transformed(&view, "world").bounds().expect("bounds");
        let margin = 0.5;
        let keep: Vec<usize> = (0..surface.len())
            .filter(|&i| {
                let p = surface.points()[i];
                (0..3).all(|a| p[a] >= seen.0[a] - margin && p[a] <= seen.1[a] + margin)
            })
            .collect();
        let target = surface.select(&keep);
        let index = SpatialIndex::build(target.points());
        let init = perturbed_init(&view, 10.0, 0.15, &mut rng);
        out.push(Case {
            name: format!("{}-{k} ({} cm)", kind.name(), voxel * 100.0),
            source: source.points().to_vec(),
            target,
            index,
            init,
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
            &dir.join(format!("scene_{k:02}_source.ply")),
            &PointCloud::new("s", c.source.clone()),
            PlyFormat::BinaryLittleEndian,
        )
        .expect("write");
        write_cloud(
            &dir.join(format!("scene_{k:02}_target.ply")),
            &c.target,
            PlyFormat::BinaryLittleEndian,
        )
        .expect("write");
        std::fs::write(
            dir.join(format!("scene_{k:02}_init.txt")),
            matrix_text(&c.init),
        )
        .expect("write");
        std::fs::write(
            dir.join(format!("scene_{k:02}_truth.txt")),
            matrix_text(&c.truth),
        )
        .expect("write");
    }
}

/// Median of `reps` timed runs after one warm-up (ms).
fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let v: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    quantile(&v, 0.5)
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
    let dir = args
        .iter()
        .find(|a| !a.starts_with("--") && a.parse::<usize>().is_err())
        .map_or_else(|| PathBuf::from("target/peer-scenes"), PathBuf::from);
    let cases = cases(n);
    export(&dir, &cases);
    let params = IcpParams::new(0.3, IcpVariant::PointToPlane);
    let mut rows = Vec::new();
    for (k, c) in cases.iter().enumerate() {
        let mut row = serde_json::json!({
            "case": k,
            "name": c.name,
            "source_points": c.source.len(),
            "target_points": c.target.len(),
        });
        // The index as ICP uses it: its 1-/2-NN tree, built on ICP's first query (kiddo's tree,
        // for k-NN and radius queries, is built only when one is asked, which ICP never does).
        let tree_ms = median_ms(5, || {
            let index = SpatialIndex::build(c.target.points());
            std::hint::black_box(index.nearest_two_within(&Point3::origin(), 0.1));
        });
        row["tree_ms"] = tree_ms.into();
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let mut result = None;
            let ms = pool.install(|| {
                median_ms(5, || {
                    result = Some(icp(
                        &c.source,
                        c.target.points(),
                        c.target.normals(),
                        &c.index,
                        &c.init,
                        &params,
                    ));
                })
            });
            let (rot, tr, iterations, queries) = match result {
                Some(Ok(o)) => (
                    rotation_angle_between(&o.result.target_from_source, &c.truth).to_degrees(),
                    translation_between(&o.result.target_from_source, &c.truth),
                    o.result.iterations,
                    o.tree_queries,
                ),
                _ => (f64::NAN, f64::NAN, 0, 0),
            };
            row["tree_queries"] = queries.into();
            row[format!("icp_ms_{threads}")] = ms.into();
            row["rot_err_deg"] = rot.into();
            row["trans_err_m"] = tr.into();
            row["iterations"] = iterations.into();
        }
        println!(
            "{:<22} src {:>6} tgt {:>6}  icp {:>7.2} ms (1 thr) {:>7.2} ms (2 thr)  tree {:>6.2} ms  err {:.3}° {:.4} m  {} it, {} queries",
            c.name,
            c.source.len(),
            c.target.len(),
            row["icp_ms_1"].as_f64().unwrap_or(f64::NAN),
            row["icp_ms_2"].as_f64().unwrap_or(f64::NAN),
            tree_ms,
            row["rot_err_deg"].as_f64().unwrap_or(f64::NAN),
            row["trans_err_m"].as_f64().unwrap_or(f64::NAN),
            row["iterations"],
            row["tree_queries"],
        );
        rows.push(row);
    }
    std::fs::write(
        dir.join("spirit.json"),
        serde_json::to_string_pretty(&rows).expect("json"),
    )
    .expect("write");
    println!(
        "wrote {} cases and spirit.json to {}",
        cases.len(),
        dir.display()
    );
}
