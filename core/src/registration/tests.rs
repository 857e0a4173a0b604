use approx::assert_relative_eq;
use nalgebra::{Isometry3, Point3, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::pipeline::{Method, PipelineParams, register};
use super::*;
use crate::cloud::{PointCloud, SpatialIndex};
use crate::lie::{pose_error, rotation_angle_between, translation_between};

/// A feature-rich, asymmetric surface: bumps plus a raised block, with analytic normals.
fn scene(n: usize, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    for _ in 0..n {
        let x: f64 = rng.random_range(-1.0..1.0);
        let y: f64 = rng.random_range(-0.8..0.8);
        let h =
            0.15 * (3.0 * x).sin() * (2.0 * y).cos() + if x > 0.3 && y > 0.2 { 0.25 } else { 0.0 };
        let dzdx = 0.45 * (3.0 * x).cos() * (2.0 * y).cos();
        let dzdy = -0.3 * (3.0 * x).sin() * (2.0 * y).sin();
        pts.push(Point3::new(x, y, h));
        normals.push(Vector3::new(-dzdx, -dzdy, 1.0).normalize());
    }
    PointCloud::from_parts("target", pts, Some(normals), None).expect("lengths match")
}

fn moved(cloud: &PointCloud, target_from_source: &Isometry3<f64>) -> PointCloud {
    // Source points are target points expressed in the source frame.
    let pts: Vec<_> = cloud
        .points()
        .iter()
        .map(|p| target_from_source.inverse_transform_point(p))
        .collect();
    PointCloud::new("source", pts)
}

#[test]
fn procrustes_recovers_known_transforms_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..50 {
        let truth = Isometry3::new(
            Vector3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
            ),
            Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            ),
        );
        let src: Vec<_> = (0..20)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        let mut dst: Vec<_> = src.iter().map(|p| truth * p).collect();
        // outliers with zero weight must not matter
        let mut w = vec![1.0; 20];
        for k in 0..5 {
            dst[k] += Vector3::new(3.0, -2.0, 1.0);
            w[k] = 0.0;
        }
        let est = weighted_procrustes(&src, &dst, Some(&w)).expect("well-posed");
        assert_relative_eq!(
            est.to_homogeneous(),
            truth.to_homogeneous(),
            epsilon = 1e-10
        );
    }
}

#[test]
fn procrustes_rejects_degenerate_input() {
    let line: Vec<_> = (0..5)
        .map(|i| Point3::new(f64::from(i), 0.0, 0.0))
        .collect();
    assert!(matches!(
        weighted_procrustes(&line, &line, None),
        Err(RegistrationError::Degenerate { .. })
    ));
    let two = [Point3::origin(), Point3::new(1.0, 0.0, 0.0)];
    assert!(matches!(
        weighted_procrustes(&two, &two, None),
        Err(RegistrationError::TooFewCorrespondences { .. })
    ));
    // A planar set is fine (the reflection fix keeps det R = +1).
    let plane = [
        Point3::origin(),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(1.0, 1.0, 0.0),
    ];
    let est = weighted_procrustes(&plane, &plane, None).expect("planar is well-posed");
    assert_relative_eq!(
        est.to_homogeneous(),
        Isometry3::identity().to_homogeneous(),
        epsilon = 1e-12
    );
}

#[test]
fn icp_variants_converge_to_the_truth_on_noise_free_data() {
    let target = scene(6000, 2);
    let truth = Isometry3::new(
        Vector3::new(0.05, -0.04, 0.03),
        Vector3::new(0.03, -0.05, 0.06),
    );
    let source = moved(&target, &truth);
    let index = SpatialIndex::build(target.points());
    for variant in [IcpVariant::PointToPoint, IcpVariant::PointToPlane] {
        let mut params = IcpParams::new(0.3, variant);
        params.max_iterations = 100;
        let out = icp(
            source.points(),
            target.points(),
            target.normals(),
            &index,
            &Isometry3::identity(),
            &params,
        )
        .expect("converges");
        let r = &out.result;
        assert!(
            rotation_angle_between(&r.target_from_source, &truth) < 1e-6,
            "{variant:?}"
        );
        assert!(
            translation_between(&r.target_from_source, &truth) < 1e-6,
            "{variant:?}"
        );
        assert_relative_eq!(r.fitness, 1.0);
        assert_eq!(r.termination, Termination::Converged);
    }
}

#[test]
fn icp_point_to_plane_needs_target_normals() {
    let target = scene(100, 3);
    let index = SpatialIndex::build(target.points());
    let err = icp(
        target.points(),
        target.points(),
        None,
        &index,
        &Isometry3::identity(),
        &IcpParams::new(0.1, IcpVariant::PointToPlane),
    );
    assert!(matches!(
        err,
        Err(RegistrationError::Cloud {
            role: CloudRole::Target,
            ..
        })
    ));
}

/// Point-to-plane registration of `points` (with `normals`) against itself.
fn covariance_of(
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    noise_m: f64,
) -> crate::lie::Covariance6 {
    let target = PointCloud::from_parts("t", points, Some(normals), None).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let noise = Normal::new(0.0, noise_m).expect("valid");
    let src: Vec<_> = target
        .points()
        .iter()
        .zip(target.normals().expect("has"))
        .map(|(p, n)| p + n * noise.sample(&mut rng))
        .collect();
    let index = SpatialIndex::build(target.points());
    let out = icp(
        &src,
        target.points(),
        target.normals(),
        &index,
        &Isometry3::identity(),
        &IcpParams::new(0.2, IcpVariant::PointToPlane),
    )
    .expect("runs");
    out.result.covariance.expect("formed")
}

#[test]
fn covariance_is_large_along_unobservable_directions() {
    // A plane z = 0: x, y translation and rotation about z are unobservable.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let plane: Vec<_> = (0..3000)
        .map(|_| {
            Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                0.0,
            )
        })
        .collect();
    let cov = covariance_of(plane, vec![Vector3::z(); 3000], 0.002);
    let d = cov.matrix().diagonal();
    let observable = d[2].max(d[3]).max(d[4]);
    for unobservable in [d[0], d[1], d[5]] {
        assert!(unobservable > 1e4 * observable, "diag {d:?}");
    }
    // A single pipe along x (radius 0.1 m): translation along and rotation about the axis are free.
    let mut pts = Vec::new();
    let mut normals = Vec::new();
    for _ in 0..3000 {
        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let x = rng.random_range(-1.0..1.0);
        normals.push(Vector3::new(0.0, a.cos(), a.sin()));
        pts.push(Point3::new(x, 0.1 * a.cos(), 0.1 * a.sin()));
    }
    let cov = covariance_of(pts, normals, 0.002);
    let d = cov.matrix().diagonal();
    let observable = d[1].max(d[2]).max(d[4]).max(d[5]);
    assert!(
        d[0] > 1e4 * observable && d[3] > 1e4 * observable,
        "diag {d:?}"
    );
}

#[test]
fn covariance_matches_monte_carlo_spread() {
    // Σ = σ²H⁻¹ is exact for linear least squares: the empirical covariance of the errors over
    // independent noise draws must agree with it (here within 25 % on the trace).
    let target = scene(1500, 6);
    let index = SpatialIndex::build(target.points());
    let normals = target.normals().expect("has");
    let noise = Normal::new(0.0, 0.003).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut errors = Vec::new();
    let mut predicted_trace = 0.0;
    let trials = 120;
    for _ in 0..trials {
        let src: Vec<_> = target
            .points()
            .iter()
            .zip(normals)
            .map(|(p, n)| p + n * noise.sample(&mut rng))
            .collect();
        let out = icp(
            &src,
            target.points(),
            Some(normals),
            &index,
            &Isometry3::identity(),
            &IcpParams::new(0.1, IcpVariant::PointToPlane),
        )
        .expect("runs");
        predicted_trace += out.result.covariance.expect("formed").trace() / f64::from(trials);
        errors.push(pose_error(
            &out.result.target_from_source,
            &Isometry3::identity(),
        ));
    }
    let mean: Vector6<f64> = errors.iter().sum::<Vector6<f64>>() / f64::from(trials);
    let empirical_trace: f64 = errors
        .iter()
        .map(|e| (e - mean).norm_squared())
        .sum::<f64>()
        / f64::from(trials - 1);
    let ratio = empirical_trace / predicted_trace;
    assert!(
        (0.75..1.33).contains(&ratio),
        "empirical/predicted trace = {ratio}"
    );
}

fn global_case() -> (PointCloud, PointCloud, Isometry3<f64>) {
    let target = scene(8000, 8);
    let truth = Isometry3::new(Vector3::new(0.8, -0.5, 0.3), Vector3::new(0.4, -0.6, 1.1));
    let source = moved(&target, &truth);
    (source, target, truth)
}

#[test]
fn global_methods_recover_large_motions() {
    let (source, target, truth) = global_case();
    let params = PipelineParams::for_voxel(0.05);
    for method in [
        Method::Ransac,
        Method::Fgr,
        Method::RansacIcp,
        Method::FgrIcp,
    ] {
        let out =
            register(&source, &target, &Isometry3::identity(), method, &params).expect("registers");
        let rot_deg = rotation_angle_between(&out.result.target_from_source, &truth).to_degrees();
        let trans = translation_between(&out.result.target_from_source, &truth);
        assert!(
            rot_deg < 3.0 && trans < 0.05,
            "{}: {rot_deg:.2}° {trans:.3} m",
            method.name()
        );
        assert!(out.correspondences > 0 && out.timings.total > 0.0);
    }
}

#[test]
fn fgr_refuses_a_negative_or_non_finite_tuple_tolerance() {
    let (source, target, _) = global_case();
    for bad in [-0.01, f64::NAN, f64::INFINITY] {
        let mut params = PipelineParams::for_voxel(0.05);
        params.fgr.tuple_tolerance_m = bad;
        let err = register(
            &source,
            &target,
            &Isometry3::identity(),
            Method::Fgr,
            &params,
        )
        .expect_err("refused");
        assert!(
            matches!(
                err,
                RegistrationError::InvalidParameter {
                    name: "FGR tuple tolerance",
                    ..
                }
            ),
            "{err}"
        );
    }
}

#[test]
fn ransac_is_deterministic_across_thread_counts() {
    let (source, target, _) = global_case();
    let params = PipelineParams::for_voxel(0.05);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            register(
                &source,
                &target,
                &Isometry3::identity(),
                Method::Ransac,
                &params,
            )
            .expect("runs")
        })
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.result.target_from_source, two.result.target_from_source);
    assert_eq!(one.result.iterations, two.result.iterations);
}

#[test]
fn pipeline_reports_bad_clouds_by_role() {
    let (source, target, _) = global_case();
    let params = PipelineParams::for_voxel(0.05);
    let empty = PointCloud::new("source", vec![]);
    match register(
        &empty,
        &target,
        &Isometry3::identity(),
        Method::Ransac,
        &params,
    ) {
        Err(RegistrationError::TooFewPoints {
            role: CloudRole::Source,
            got: 0,
            ..
        }) => {}
        other => panic!("expected a source error, got {other:?}"),
    }
    let nan_only = PointCloud::new("target", vec![Point3::new(f64::NAN, 0.0, 0.0); 50]);
    match register(
        &source,
        &nan_only,
        &Isometry3::identity(),
        Method::IcpPlane,
        &params,
    ) {
        Err(RegistrationError::TooFewPoints {
            role: CloudRole::Target,
            got: 0,
            dropped: 50,
            ..
        }) => {}
        other => panic!("expected a target error, got {other:?}"),
    }
    let mut pts = source.points().to_vec();
    pts.extend([
        Point3::new(f64::NAN, 1.0, 2.0),
        Point3::new(0.0, f64::INFINITY, 0.0),
    ]);
    let dirty = PointCloud::new("source", pts);
    let out = register(
        &dirty,
        &target,
        &Isometry3::identity(),
        Method::Ransac,
        &params,
    )
    .expect("NaNs are dropped");
    assert_eq!(out.source_non_finite_dropped, 2);
    let bad = PipelineParams::for_voxel(-1.0);
    assert!(
        register(
            &source,
            &target,
            &Isometry3::identity(),
            Method::IcpPlane,
            &bad
        )
        .is_err()
    );
}

/// The neighbour cache (kept neighbours, and re-queries bounded by the last two neighbours)
/// changes no answer: along a path of poses that converges like ICP's, each cached pass equals
/// a fresh pass at the same pose, bit for bit, while querying the tree less.
#[test]
fn cached_alignment_passes_equal_fresh_ones() {
    use super::alignment::{NeighbourCache, ResidualKind, evaluate_alignment_cached};
    let target = scene(3000, 41);
    let index = SpatialIndex::build(target.points());
    let truth = Isometry3::new(
        Vector3::new(0.05, -0.03, 0.02),
        Vector3::new(0.02, 0.05, -0.04),
    );
    let mut source = moved(&target, &truth);
    // Noise, so neighbours are not exact copies.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noise = Normal::new(0.0, 0.004).expect("sigma");
    let pts: Vec<Point3<f64>> = source
        .points()
        .iter()
        .map(|p| p + Vector3::from_fn(|_, _| noise.sample(&mut rng)))
        .collect();
    source = PointCloud::new("source", pts);
    let mut cache = NeighbourCache::new(source.len());
    let start = Isometry3::new(Vector3::new(0.2, 0.1, -0.1), Vector3::new(0.1, -0.1, 0.15));
    for step in 0..12 {
        // Geometric approach to the truth, with a small wobble.
        let f = 0.5f64.powi(step);
        let pose = Isometry3::new(
            start.translation.vector * f + truth.translation.vector * (1.0 - f),
            start.rotation.scaled_axis() * f + truth.rotation.scaled_axis() * (1.0 - f),
        );
        for kind in [ResidualKind::PointToPlane, ResidualKind::PointToPoint] {
            let cached = evaluate_alignment_cached(
                source.points(),
                target.points(),
                target.normals(),
                &index,
                &pose,
                0.3,
                kind,
                &mut cache,
            );
            let fresh = evaluate_alignment(
                source.points(),
                target.points(),
                target.normals(),
                &index,
                &pose,
                0.3,
                kind,
            );
            assert_eq!(cached, fresh, "step {step}");
        }
    }
    assert!(
        cache.queries < 12 * source.len() * 3 / 4,
        "the cache saved little: {} queries",
        cache.queries
    );
}
