//! Perception benchmarks (issue #2 figures): `cargo bench -p spirit-core --bench perception [-- NAME…]`
//! with NAME among `icp`, `fpfh`, `kdtree`, `ransac`, `noisy`, `memory` (all but `memory` by default;
//! `memory` must run alone, since it reports the process's peak resident set).
//!
//! Each timing is the median (and p90) of repeated runs after warm-up, single-threaded (a
//! one-thread rayon pool) and on both cores, on twin data at 5 cm voxels unless stated.

use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spirit_core::cloud::{
    NormalsParams, PointCloud, SpatialIndex, brute_force_knn, estimate_normals,
};
use spirit_core::eval::registration::{EvalSetup, Scope, perturbed_init, quantile};
use spirit_core::features::{FpfhParams, compute_fpfh};
use spirit_core::lie::{rotation_angle_between, translation_between};
use spirit_core::registration::pipeline::{
    Method, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use spirit_core::registration::{CloudRole, IcpParams, IcpVariant, icp};
use spirit_core::sim::{NoiseParams, add_noise};
use spirit_core::twin::{DepthCamera, DigitalTwin, PinholeIntrinsics};

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

/// Median and p90 (ms) of `reps` timed runs after `warmup` untimed ones.
fn time_ms(warmup: usize, reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..warmup {
        f();
    }
    let samples: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    (quantile(&samples, 0.5), quantile(&samples, 0.9))
}

fn report(name: &str, threads: usize, (median, p90): (f64, f64), extra: &str) {
    println!("{name:<48} {threads} thr  median {median:>9.3} ms  p90 {p90:>9.3} ms  {extra}");
}

fn setup() -> EvalSetup {
    EvalSetup::new(
        DigitalTwin::mockup().expect("twin"),
        PipelineParams::for_voxel(0.05),
        DepthCamera::default(),
    )
    .expect("setup")
}

fn bench_icp() {
    // Point-to-plane ICP from the truth perturbed by 10°/0.15 m, as in issue #2, on twin views:
    // the default sensor at 5 cm voxels, and a 640×480 sensor at 2.5 cm voxels whose clouds match
    // the sizes (≈ 4.3k source / 6.7k target points).
    for (label, camera, voxel) in [
        ("default sensor, 5 cm", DepthCamera::default(), 0.05),
        (
            "640x480 sensor, 2.5 cm",
            DepthCamera {
                intrinsics: PinholeIntrinsics::from_fov(640, 480, 60f64.to_radians()),
                ..DepthCamera::default()
            },
            0.025,
        ),
    ] {
        let params = PipelineParams::for_voxel(voxel);
        let scene_setup = EvalSetup {
            camera,
            ..setup_with(&params)
        };
        let scenes = scene_setup.scenes(8, None, 0).expect("scenes");
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let cases: Vec<(PreparedCloud, Isometry3<f64>, Isometry3<f64>, Scope)> = scenes
            .iter()
            .map(|s| {
                let (_, truth) = scene_setup.target_and_truth(s, Scope::Partitioned);
                let src = PreparedCloud::prepare(
                    &s.source,
                    CloudRole::Source,
                    &params,
                    &Point3::origin(),
                    false,
                    &mut StageTimings::default(),
                )
                .expect("prepares");
                (
                    src,
                    truth,
                    perturbed_init(&truth, 10.0, 0.15, &mut rng),
                    Scope::Partitioned,
                )
            })
            .collect();
        let sizes: Vec<usize> = cases.iter().map(|c| c.0.cloud.len()).collect();
        let tsizes: Vec<usize> = scenes
            .iter()
            .map(|s| {
                scene_setup
                    .target_and_truth(s, Scope::Partitioned)
                    .0
                    .cloud
                    .len()
            })
            .collect();
        for threads in [1, 2] {
            let p = pool(threads);
            let mut errors = Vec::new();
            let mut failures = 0;
            let t = p.install(|| {
                time_ms(2, 5, || {
                    errors.clear();
                    failures = 0;
                    for (k, (src, truth, init, scope)) in cases.iter().enumerate() {
                        let target = scene_setup.target_and_truth(&scenes[k], *scope).0;
                        match icp(
                            src.cloud.points(),
                            target.cloud.points(),
                            target.cloud.normals(),
                            &target.index,
                            init,
                            &IcpParams::new(0.3, IcpVariant::PointToPlane),
                        ) {
                            Ok(o) => errors.push((
                                rotation_angle_between(&o.result.target_from_source, truth)
                                    .to_degrees(),
                                translation_between(&o.result.target_from_source, truth),
                            )),
                            Err(e) => {
                                failures += 1;
                                eprintln!("  {:?}: {e}", scenes[k].mode);
                            }
                        }
                    }
                })
            });
            let per = (t.0 / cases.len() as f64, t.1 / cases.len() as f64);
            let rot: Vec<f64> = errors.iter().map(|e| e.0).collect();
            let tr: Vec<f64> = errors.iter().map(|e| e.1).collect();
            report(
                &format!("icp point-to-plane ({label})"),
                threads,
                per,
                &format!(
                    "per frame; source {}–{} pts, target {}–{} pts; median error {:.3}° {:.4} m; {failures} failed",
                    sizes.iter().min().unwrap_or(&0),
                    sizes.iter().max().unwrap_or(&0),
                    tsizes.iter().min().unwrap_or(&0),
                    tsizes.iter().max().unwrap_or(&0),
                    quantile(&rot, 0.5),
                    quantile(&tr, 0.5)
                ),
            );
        }
    }
}

fn setup_with(params: &PipelineParams) -> EvalSetup {
    EvalSetup::new(
        DigitalTwin::mockup().expect("twin"),
        *params,
        DepthCamera::default(),
    )
    .expect("setup")
}

fn bench_fpfh(setup: &EvalSetup) {
    // FPFH (5 × voxel, 100 nn) of the whole twin at 5 cm (≈ 10k points) and of a 6.7k-point crop.
    let whole = &setup.global_target.cloud;
    let keep: Vec<usize> = (0..whole.len())
        .filter(|&i| whole.points()[i].x > -1.4)
        .collect();
    let crop = whole.select(&keep[..keep.len().min(6700)]);
    for cloud in [&crop, whole] {
        let index = SpatialIndex::build(cloud.points());
        for threads in [1, 2] {
            let t = pool(threads).install(|| {
                time_ms(2, 10, || {
                    let f = compute_fpfh(
                        cloud,
                        &index,
                        FpfhParams {
                            radius_m: 0.25,
                            max_nn: 100,
                        },
                    )
                    .expect("fpfh");
                    std::hint::black_box(f);
                })
            });
            report(&format!("fpfh {} points", cloud.len()), threads, t, "");
        }
    }
}

fn bench_kdtree() {
    // Build + 10k k-NN(30) queries vs the brute-force oracle, on twin clouds of 100k points and
    // of a raw VGA depth frame's size (307,200).
    for n in [100_000, 307_200] {
        bench_kdtree_n(n);
    }
}

fn bench_kdtree_n(n: usize) {
    let twin = DigitalTwin::mockup().expect("twin");
    let area: f64 = twin.parts.iter().map(|p| p.mesh.area()).sum();
    let dense = twin.sample_cloud(1.05 * n as f64 / area, 2);
    let points: Vec<Point3<f64>> = dense.points()[..n.min(dense.len())].to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let queries: Vec<Point3<f64>> = (0..10_000)
        .map(|_| {
            points[rng.random_range(0..points.len())] + nalgebra::Vector3::new(0.01, -0.01, 0.005)
        })
        .collect();
    let p = pool(1);
    let tree = p.install(|| {
        time_ms(1, 5, || {
            let index = SpatialIndex::build(&points);
            for q in &queries {
                std::hint::black_box(index.knn(q, 30));
            }
        })
    });
    report(
        &format!("kdtree build + 10k knn(30), {} points", points.len()),
        1,
        tree,
        "",
    );
    let brute = p.install(|| {
        time_ms(0, 1, || {
            for q in &queries {
                std::hint::black_box(brute_force_knn(&points, q, 30));
            }
        })
    });
    report(
        &format!("brute force 10k knn(30), {} points", points.len()),
        1,
        brute,
        &format!("speed-up {:.0}×", brute.0 / tree.0),
    );
}

fn bench_ransac(setup: &EvalSetup, scenes: usize) {
    // Partitioned RANSAC + ICP on nominal test views: per-frame time (source preparation
    // included, the static partition prepared once) and success rate.
    let list = setup.scenes(scenes, None, 7).expect("scenes");
    for threads in [1, 2] {
        let p = pool(threads);
        let mut times = Vec::new();
        let mut ok = 0;
        for s in &list {
            let (target, truth) = setup.target_and_truth(s, Scope::Partitioned);
            let t = Instant::now();
            let out = p.install(|| {
                let src = PreparedCloud::prepare(
                    &s.source,
                    CloudRole::Source,
                    &setup.params,
                    &Point3::origin(),
                    true,
                    &mut StageTimings::default(),
                )?;
                register_prepared(
                    &src,
                    target,
                    &Isometry3::identity(),
                    Method::RansacIcp,
                    &setup.params,
                )
            });
            times.push(t.elapsed().as_secs_f64() * 1e3);
            if let Ok(o) = out {
                let pose = o.result.target_from_source;
                ok += usize::from(
                    rotation_angle_between(&pose, &truth).to_degrees() < 5.0
                        && translation_between(&pose, &truth) < 0.1,
                );
            }
        }
        report(
            &format!("partitioned ransac+icp, {scenes} nominal views"),
            threads,
            (quantile(&times, 0.5), quantile(&times, 0.9)),
            &format!(
                "success {ok}/{scenes} = {:.1} %",
                100.0 * ok as f64 / scenes as f64
            ),
        );
    }
}

fn bench_noisy(setup: &EvalSetup, scenes: usize) {
    // The demo's per-frame perception (partitioned RANSAC + ICP, the source prepared per frame)
    // on clean views and on the same views during a noise burst (`add_noise`, the failures
    // scenario's default: half the points displaced by 10 cm): where the time goes, and how many
    // points each stage sees. Two threads, as in the demo.
    let list = setup.scenes(scenes, None, 11).expect("scenes");
    let p = pool(2);
    let params = setup.params;
    for (label, noisy) in [("clean", false), ("noise burst", true)] {
        let mut totals = Vec::new();
        let mut stages = StageTimings::default();
        let mut points = 0usize;
        let mut ok = 0usize;
        for (k, s) in list.iter().enumerate() {
            let (target, truth) = setup.target_and_truth(s, Scope::Partitioned);
            let cloud = if noisy {
                add_noise(&s.source, &NoiseParams::default(), k as u64)
            } else {
                s.source.clone()
            };
            let t = Instant::now();
            let mut prep = StageTimings::default();
            let out = p.install(|| {
                let src = PreparedCloud::prepare(
                    &cloud,
                    CloudRole::Source,
                    &params,
                    &Point3::origin(),
                    true,
                    &mut prep,
                )?;
                register_prepared(
                    &src,
                    target,
                    &Isometry3::identity(),
                    Method::RansacIcp,
                    &params,
                )
            });
            totals.push(t.elapsed().as_secs_f64() * 1e3);
            stages.downsample += prep.downsample;
            stages.normals += prep.normals;
            stages.features += prep.features;
            if let Ok(o) = out {
                stages.total += o.timings.features;
                stages.global += o.timings.global;
                stages.refine += o.timings.refine;
                points += o.source_points;
                let pose = o.result.target_from_source;
                ok += usize::from(
                    rotation_angle_between(&pose, &truth).to_degrees() < 5.0
                        && translation_between(&pose, &truth) < 0.1,
                );
            }
        }
        let n = list.len() as f64;
        report(
            &format!("demo perception, {scenes} views, {label}"),
            2,
            (quantile(&totals, 0.5), quantile(&totals, 0.9)),
            &format!(
                "max {:.1} ms; mean ms: down {:.1} normals {:.1} fpfh {:.1} match {:.1} ransac {:.1} icp {:.1}; {:.0} source pts; within 5°/10 cm {ok}/{scenes}",
                totals.iter().copied().fold(0.0, f64::max),
                stages.downsample / n,
                stages.normals / n,
                stages.features / n,
                stages.total / n,
                stages.global / n,
                stages.refine / n,
                points as f64 / n
            ),
        );
    }
}

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn bench_memory() {
    // A 1 M-point cloud with normals, its k-d tree and FPFH (f32) held at once: peak RSS.
    let twin = DigitalTwin::mockup().expect("twin");
    let area: f64 = twin.parts.iter().map(|p| p.mesh.area()).sum();
    let cloud = {
        let raw = twin.sample_cloud(1.0e6 / area, 4);
        PointCloud::new("world", raw.points().to_vec())
    };
    let before = peak_rss_mb();
    let t = Instant::now();
    let index = SpatialIndex::build(cloud.points());
    let normals = estimate_normals(
        &cloud,
        &index,
        NormalsParams {
            radius_m: 0.02,
            max_nn: 30,
        },
        &Point3::new(0.0, -3.0, 3.0),
    )
    .expect("normals");
    let cloud = cloud.with_normals(normals).expect("normals");
    let fpfh = compute_fpfh(
        &cloud,
        &index,
        FpfhParams {
            radius_m: 0.05,
            max_nn: 100,
        },
    )
    .expect("fpfh");
    let secs = t.elapsed().as_secs_f64();
    println!(
        "memory: {} points with normals, k-d tree and FPFH ({} descriptors): peak RSS {:.0} MB (before building: {:.0} MB), {:.1} s on 2 threads",
        cloud.len(),
        fpfh.len(),
        peak_rss_mb(),
        before,
        secs
    );
    std::hint::black_box((&cloud, &index, &fpfh));
}

/// Writes the ICP frames of the 640×480 configuration and the 6.7k FPFH cloud to `dir`, so that
/// `benches/peers.py` can time Open3D and small_gicp on exactly the same data.
fn export_for_peers(dir: &std::path::Path) {
    use spirit_core::cloud::ply::{PlyFormat, write_cloud};
    std::fs::create_dir_all(dir).expect("mkdir");
    let params = PipelineParams::for_voxel(0.025);
    let camera = DepthCamera {
        intrinsics: PinholeIntrinsics::from_fov(640, 480, 60f64.to_radians()),
        ..DepthCamera::default()
    };
    let setup = EvalSetup {
        camera,
        ..setup_with(&params)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let text = |p: &Isometry3<f64>| {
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
    };
    for (k, s) in setup.scenes(8, None, 0).expect("scenes").iter().enumerate() {
        let (target, truth) = setup.target_and_truth(s, Scope::Partitioned);
        let src = PreparedCloud::prepare(
            &s.source,
            CloudRole::Source,
            &params,
            &Point3::origin(),
            false,
            &mut StageTimings::default(),
        )
        .expect("prepares");
        let init = perturbed_init(&truth, 10.0, 0.15, &mut rng);
        write_cloud(
            &dir.join(format!("icp_{k}_source.ply")),
            &PointCloud::new("s", src.cloud.points().to_vec()),
            PlyFormat::BinaryLittleEndian,
        )
        .expect("write");
        write_cloud(
            &dir.join(format!("icp_{k}_target.ply")),
            &target.cloud,
            PlyFormat::BinaryLittleEndian,
        )
        .expect("write");
        std::fs::write(dir.join(format!("icp_{k}_init.txt")), text(&init)).expect("write");
        std::fs::write(dir.join(format!("icp_{k}_truth.txt")), text(&truth)).expect("write");
    }
    let base = self::setup();
    let whole = &base.global_target.cloud;
    let keep: Vec<usize> = (0..whole.len())
        .filter(|&i| whole.points()[i].x > -1.4)
        .collect();
    write_cloud(
        &dir.join("fpfh_6700.ply"),
        &whole.select(&keep[..keep.len().min(6700)]),
        PlyFormat::BinaryLittleEndian,
    )
    .expect("write");
    println!("wrote peer benchmark inputs to {}", dir.display());
}

fn main() {
    if let Some(pos) = std::env::args().position(|a| a == "export") {
        let dir = std::env::args()
            .nth(pos + 1)
            .unwrap_or_else(|| "target/peer-bench".into());
        export_for_peers(std::path::Path::new(&dir));
        return;
    }
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let want = |name: &str| {
        if args.is_empty() {
            name != "memory"
        } else {
            args.iter().any(|a| a == name)
        }
    };
    if want("memory") {
        bench_memory();
        return;
    }
    println!(
        "spirit perception benchmarks ({} logical CPUs)",
        std::thread::available_parallelism().map_or(0, std::num::NonZero::get)
    );
    let setup = setup();
    if want("icp") {
        bench_icp();
    }
    if want("fpfh") {
        bench_fpfh(&setup);
    }
    if want("kdtree") {
        bench_kdtree();
    }
    if want("ransac") {
        bench_ransac(&setup, 200);
    }
    if want("noisy") {
        bench_noisy(&setup, 40);
    }
}
