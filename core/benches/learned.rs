//! Learned-perception benchmarks (issue #5 figures): `cargo bench -p spirit-core --bench learned`.
//!
//! On raw 5,000-point sensor clouds (ray-cast views around each mode's key view, thinned evenly
//! to 5,000 points), single-threaded (a one-thread rayon pool; faer's solves are sequential):
//! the full pipeline (down-sampling, normals, FPFH, correspondences, network, Σ) per frame, the
//! estimate-only time (same without the GP), and their ratio — for the committed experts
//! (`assets/models`, or the folder in `SPIRIT_BENCH_MODELS`), for the same GP on 64 inducing
//! views evenly spaced and on 64 and 128 chosen greedily (DTC), and for the same networks with a
//! last-layer GP; and the optional ICP refinement of the regressed pose (point-to-plane, from the
//! regressed pose, against the partition).

use std::path::Path;
use std::time::Instant;

use spirit_core::cloud::{PointCloud, SpatialIndex};
use spirit_core::eval::registration::{TWIN_DENSITY_PER_M2, quantile};
use spirit_core::learned::input::{correspondences_prepared, prepare_source, prepare_target};
use spirit_core::learned::refinement::refine_with_icp;
use spirit_core::learned::{
    BayesianLayers, Expert, GpConfig, InducingSelection, UncertaintyKind, model_file,
};
use spirit_core::twin::{DepthCamera, DigitalTwin, TaskMode, ViewSamplingParams, sample_views};

const POINTS: usize = 5000;
const VIEWS_PER_MODE: usize = 20;
const REPS: usize = 5;

fn thin(cloud: &PointCloud, n: usize) -> PointCloud {
    let pts = cloud.points();
    let picked: Vec<_> = (0..n.min(pts.len()))
        .map(|k| pts[k * pts.len() / n.min(pts.len())])
        .collect();
    PointCloud::new("sensor", picked)
}

fn main() {
    let models = std::env::var_os("SPIRIT_BENCH_MODELS").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/models"),
        std::path::PathBuf::from,
    );
    println!("experts: {}", models.display());
    let twin = DigitalTwin::mockup().expect("twin");
    let bvh = twin.bvh().expect("bvh");
    let index = SpatialIndex::build(twin.sample_cloud(TWIN_DENSITY_PER_M2, 1).points());
    let camera = DepthCamera::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let mut all: [Vec<f64>; 8] = Default::default();
    for mode in TaskMode::ALL {
        let path = models.join(format!("{mode}.safetensors"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let expert = model_file::decode(&bytes).expect("expert");
        let variant = |gp: GpConfig| {
            let mut config = expert.config();
            config.gp = gp;
            Expert::from_config(
                config,
                expert.net.clone(),
                expert.gp_train_global().to_vec(),
            )
            .expect("variant")
        };
        let last = variant(GpConfig {
            layers: BayesianLayers::Last,
            ..expert.gp
        });
        let sparse = [
            (64, InducingSelection::Stride),
            (64, InducingSelection::Greedy),
            (128, InducingSelection::Greedy),
        ]
        .map(|(m, inducing_selection)| {
            variant(GpConfig {
                inducing: Some(m),
                inducing_selection,
                ..expert.gp
            })
        });
        let target = prepare_target(&twin.partition_cloud(mode, &bvh).expect("q"), &expert.input)
            .expect("target");
        let params = ViewSamplingParams {
            count: VIEWS_PER_MODE,
            seed: 77,
            ..ViewSamplingParams::default()
        };
        let views = sample_views(twin.partition(mode), &index, &params).expect("views");
        for (i, world_from_sensor) in views.views.iter().enumerate() {
            let raw = camera
                .capture(&bvh, world_from_sensor, i as u64)
                .expect("capture");
            if raw.len() < POINTS {
                continue;
            }
            let cloud = thin(&raw, POINTS);
            pool.install(|| {
                for _ in 0..REPS {
                    let t = Instant::now();
                    let source = prepare_source(&cloud, &expert.input).expect("source");
                    let x =
                        correspondences_prepared(&source, &target, &expert.input).expect("input");
                    let features = t.elapsed().as_secs_f64() * 1e3;
                    let t = Instant::now();
                    let _ = std::hint::black_box(expert.regress(&x).expect("regress"));
                    let network = t.elapsed().as_secs_f64() * 1e3;
                    let t = Instant::now();
                    let p = expert.predict(&x).expect("predict");
                    let _ = std::hint::black_box(expert.covariance(&p, UncertaintyKind::Gp));
                    let with_gp = t.elapsed().as_secs_f64() * 1e3;
                    let t = Instant::now();
                    let _ = std::hint::black_box(
                        refine_with_icp(&source, &target, &expert.input, &p.partition_from_sensor)
                            .expect("ICP"),
                    );
                    let icp = t.elapsed().as_secs_f64() * 1e3;
                    let t = Instant::now();
                    let p = last.predict(&x).expect("predict");
                    let _ = std::hint::black_box(last.covariance(&p, UncertaintyKind::Gp));
                    let with_last = t.elapsed().as_secs_f64() * 1e3;
                    let mut sparse_ms = [0.0; 3];
                    for (slot, e) in sparse_ms.iter_mut().zip(&sparse) {
                        let t = Instant::now();
                        let p = e.predict(&x).expect("predict");
                        let _ = std::hint::black_box(e.covariance(&p, UncertaintyKind::Gp));
                        *slot = t.elapsed().as_secs_f64() * 1e3;
                    }
                    for (slot, v) in all.iter_mut().zip([
                        features,
                        network,
                        with_gp,
                        with_last,
                        sparse_ms[0],
                        sparse_ms[1],
                        sparse_ms[2],
                        icp,
                    ]) {
                        slot.push(v);
                    }
                }
            });
        }
    }
    let [
        features,
        network,
        with_gp,
        with_last,
        with_64,
        with_64_greedy,
        with_128_greedy,
        icp,
    ] = &all;
    let median = |v: &[f64]| quantile(v, 0.5);
    let frame_rt = median(features) + median(network);
    let frame_gp = median(features) + median(with_gp);
    let frame_last = median(features) + median(with_last);
    println!(
        "{} views × {REPS} runs ({POINTS}-point raw clouds, 4 modes), 1 thread, medians:",
        features.len() / REPS
    );
    println!(
        "  features + correspondences        {:>8.3} ms",
        median(features)
    );
    println!(
        "  network (estimate only)           {:>8.3} ms",
        median(network)
    );
    println!(
        "  network + the experts' GP + Σ     {:>8.3} ms",
        median(with_gp)
    );
    println!(
        "  network + last-layer NTK GP + Σ   {:>8.3} ms",
        median(with_last)
    );
    println!(
        "  ICP refinement                    {:>8.3} ms",
        median(icp)
    );
    println!(
        "  per frame: estimate only {frame_rt:.3} ms ({:.1} frames/s)",
        1e3 / frame_rt
    );
    println!(
        "  per frame: with the experts' GP Σ {frame_gp:.3} ms ({:.1} frames/s), ratio {:.3}",
        1e3 / frame_gp,
        frame_gp / frame_rt
    );
    for (name, v) in [
        ("sparse whole-head GP, M = 64 evenly spaced", with_64),
        ("sparse whole-head GP, M = 64 greedy", with_64_greedy),
        ("sparse whole-head GP, M = 128 greedy", with_128_greedy),
    ] {
        let frame = median(features) + median(v);
        println!(
            "  per frame: with {name} {frame:.3} ms ({:.1} frames/s), ratio {:.3}",
            1e3 / frame,
            frame / frame_rt
        );
    }
    println!(
        "  per frame: with last-layer GP Σ {frame_last:.3} ms ({:.1} frames/s), ratio {:.3}",
        1e3 / frame_last,
        frame_last / frame_rt
    );
    let frame_icp = frame_gp + median(icp);
    println!(
        "  per frame: with the experts' GP Σ and ICP refinement {frame_icp:.3} ms ({:.1} frames/s)",
        1e3 / frame_icp
    );
}
