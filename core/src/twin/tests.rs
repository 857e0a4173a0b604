use approx::assert_relative_eq;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::mesh_io::{export_twin, load_twin};
use super::primitives::{cuboid, cylinder, quad, torus};
use super::*;
use crate::cloud::SpatialIndex;

/// Signed volume by the divergence theorem: Σ a·(b×c)/6 over triangles. Positive iff the
/// triangles wind outward.
fn signed_volume(m: &TriangleMesh) -> f64 {
    (0..m.triangles().len())
        .map(|i| {
            let [a, b, c] = m.corners(i);
            a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
        })
        .sum()
}

#[test]
fn primitives_are_closed_and_wound_outward() {
    let pose = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.3, 0.2, -0.4));
    let b = cuboid("b", &pose, Vector3::new(0.1, 0.2, 0.3)).expect("valid");
    assert_relative_eq!(signed_volume(&b), 8.0 * 0.1 * 0.2 * 0.3, epsilon = 1e-12);
    assert_relative_eq!(
        b.area(),
        8.0 * (0.1 * 0.2 + 0.2 * 0.3 + 0.1 * 0.3),
        epsilon = 1e-12
    );
    // A 32-gon prism: area of the polygon n/2 r² sin(2π/n) times the length.
    let n = 32.0;
    let c = cylinder(
        "c",
        Point3::new(0.0, 0.0, 1.0),
        Point3::new(1.0, 1.0, 2.0),
        0.1,
        32,
    )
    .expect("valid");
    let polygon = n / 2.0 * 0.01 * (std::f64::consts::TAU / n).sin();
    assert_relative_eq!(signed_volume(&c), polygon * 3f64.sqrt(), epsilon = 1e-12);
    // A faceted torus approaches 2π²Rr² from below.
    let t = torus("t", &pose, 0.18, 0.02, (96, 24)).expect("valid");
    let exact = 2.0 * std::f64::consts::PI.powi(2) * 0.18 * 0.02 * 0.02;
    let v = signed_volume(&t);
    assert!(v > 0.97 * exact && v < exact, "{v} vs {exact}");
    // Outward normals of a box point away from its centre.
    for i in 0..b.triangles().len() {
        let [p, _, _] = b.corners(i);
        assert!(
            b.face_normal(i)
                .dot(&(p - Point3::from(pose.translation.vector)))
                > 0.0
        );
    }
}

#[test]
fn meshes_reject_bad_geometry() {
    let tri = vec![
        Point3::origin(),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(2.0, 0.0, 0.0),
    ];
    assert!(matches!(
        TriangleMesh::new("line", tri.clone(), vec![[0, 1, 2]]),
        Err(TwinError::ZeroArea { .. })
    ));
    assert!(matches!(
        TriangleMesh::new("idx", tri.clone(), vec![[0, 1, 7]]),
        Err(TwinError::BadIndex { index: 7, .. })
    ));
    let mut nan = tri;
    nan[1].x = f64::NAN;
    assert!(matches!(
        TriangleMesh::new("nan", nan, vec![[0, 1, 2]]),
        Err(TwinError::NonFiniteVertex { vertex: 1, .. })
    ));
    let ok = TriangleMesh::new(
        "mixed",
        vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 1, 3]],
    )
    .expect("one good triangle");
    assert_eq!(ok.degenerate_dropped(), 1);
}

/// The nearest hit over every triangle, by the plane–ray formula and a barycentric inside test
/// (a second algorithm to Möller–Trumbore): distance and the lowest triangle index at it.
fn brute_force_cast(
    mesh: &TriangleMesh,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    max_m: f64,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for i in 0..mesh.triangles().len() {
        if let Some(s) = plane_hit(mesh, i, origin, dir, max_m)
            && best.is_none_or(|(b, _)| s < b)
        {
            best = Some((s, i));
        }
    }
    best
}

/// Where the ray meets triangle `i` (plane–ray distance, barycentric inside test), if it does.
fn plane_hit(
    mesh: &TriangleMesh,
    i: usize,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    max_m: f64,
) -> Option<f64> {
    let [a, b, c] = mesh.corners(i);
    let n = (b - a).cross(&(c - a));
    let denom = n.dot(dir);
    if denom.abs() < 1e-14 {
        return None;
    }
    let s = n.dot(&(a - origin)) / denom;
    if s <= 1e-12 || s > max_m {
        return None;
    }
    let p = origin + dir * s;
    let tolerance = 1e-9 * n.norm();
    [(a, b), (b, c), (c, a)]
        .iter()
        .all(|(u, v)| (v - u).cross(&(p - u)).dot(&n) >= -tolerance)
        .then_some(s)
}

/// Casts `rays` random rays from `origins` towards `targets` and holds the BVH to brute force:
/// the same hit or miss, the same distance, the same triangle where the nearest is unambiguous.
fn assert_bvh_matches_brute_force(
    mesh: &TriangleMesh,
    seed: u64,
    rays: usize,
    origins: &[std::ops::Range<f64>; 3],
    targets: &[std::ops::Range<f64>; 3],
) -> usize {
    let bvh = Bvh::build(mesh);
    assert_eq!(bvh.len(), mesh.triangles().len());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut hits = 0;
    let pick = |rng: &mut ChaCha8Rng, r: &[std::ops::Range<f64>; 3]| {
        Point3::new(
            rng.random_range(r[0].clone()),
            rng.random_range(r[1].clone()),
            rng.random_range(r[2].clone()),
        )
    };
    for _ in 0..rays {
        let origin = pick(&mut rng, origins);
        let target = pick(&mut rng, targets);
        let dir = (target - origin).normalize();
        let fast = bvh.cast(&origin, &dir, 10.0);
        match (fast, brute_force_cast(mesh, &origin, &dir, 10.0)) {
            (Some(h), Some((s, _))) => {
                assert_relative_eq!(h.distance_m, s, epsilon = 1e-9);
                // The triangle it names is hit there (on a shared edge either neighbour may be
                // named), and the normal is that triangle's.
                let at = plane_hit(mesh, h.triangle, &origin, &dir, 10.0);
                assert!(
                    at.is_some_and(|t| (t - s).abs() < 1e-9),
                    "triangle {} is not hit at {s} m (plane formula: {at:?})",
                    h.triangle
                );
                let [a, b, c] = mesh.corners(h.triangle);
                let n = (b - a).cross(&(c - a)).normalize();
                assert_relative_eq!(h.normal, n, epsilon = 1e-9);
                hits += 1;
            }
            (None, None) => {}
            other => panic!("BVH and brute force disagree: {other:?}"),
        }
    }
    hits
}

#[test]
fn bvh_matches_brute_force_ray_casting() {
    let twin = DigitalTwin::mockup().expect("builds");
    let mesh = twin.merged_mesh().expect("merges");
    let hits = assert_bvh_matches_brute_force(
        &mesh,
        3,
        400,
        &[-3.0..3.0, -1.5..-0.5, 0.5..2.5],
        &[-3.0..3.0, -0.3..0.3, 0.0..2.0],
    );
    assert!(hits > 100, "only {hits} hits");
}

/// Long thin facets in every direction (pipes at random angles, crossing) and a dense cluster of
/// small ones: the geometry where a BVH's boxes overlap most, so a traversal that prunes wrongly
/// would show.
#[test]
fn bvh_matches_brute_force_on_crossing_slivers() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut parts = Vec::new();
    for i in 0..40 {
        let a = Point3::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(0.0..2.0),
        );
        let dir = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        let b = a + dir * rng.random_range(0.5..4.0);
        parts
            .push(cylinder(&format!("p{i}"), a, b, rng.random_range(0.01..0.2), 24).expect("pipe"));
    }
    parts.push(
        torus(
            "t",
            &Isometry3::translation(0.0, 0.0, 1.0),
            0.5,
            0.1,
            (64, 24),
        )
        .expect("torus"),
    );
    let mesh = TriangleMesh::merged("slivers", &parts).expect("merges");
    let hits = assert_bvh_matches_brute_force(
        &mesh,
        5,
        600,
        &[-4.0..4.0, -4.0..-3.0, 0.0..3.0],
        &[-2.0..2.0, -2.0..2.0, 0.0..2.0],
    );
    assert!(hits > 200, "only {hits} hits");
}

#[test]
fn depth_camera_sees_a_wall_at_its_true_depth() {
    // A wall 2 m in front of a camera at the origin looking along +y (world).
    let wall = quad(
        "wall",
        &Isometry3::new(
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        ),
        5.0,
        5.0,
    )
    .expect("valid");
    let bvh = Bvh::build(&wall);
    let camera = DepthCamera {
        noise: DepthNoise::NONE,
        max_depth_m: 5.0,
        ..DepthCamera::default()
    };
    let pose = look_at(&Point3::origin(), &Point3::new(0.0, 1.0, 0.0)).expect("valid");
    let cloud = camera.capture(&bvh, &pose, 0).expect("renders");
    assert_eq!(cloud.len(), 160 * 120, "every pixel sees the wall");
    for p in cloud.points() {
        assert_relative_eq!(p.z, 2.0, epsilon = 1e-9);
    }
    // Noise: the spread of depths matches σ(2 m).
    let noisy = DepthCamera {
        noise: DepthNoise {
            dropout: 0.0,
            ..DepthNoise::KINECT_LIKE
        },
        max_depth_m: 5.0,
        ..DepthCamera::default()
    };
    let c = noisy.capture(&bvh, &pose, 1).expect("renders");
    let var = c.points().iter().map(|p| (p.z - 2.0).powi(2)).sum::<f64>() / c.len() as f64;
    let sigma = DepthNoise::KINECT_LIKE.sigma_m(2.0);
    assert!(
        (var.sqrt() / sigma - 1.0).abs() < 0.05,
        "{} vs {sigma}",
        var.sqrt()
    );
    // Same seed, same frame, whatever the thread count.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let single = pool.install(|| noisy.capture(&bvh, &pose, 1).expect("renders"));
    assert_eq!(single, c);
    // Range limit: the wall beyond max depth disappears.
    let short = DepthCamera {
        max_depth_m: 1.5,
        ..camera
    };
    assert!(short.capture(&bvh, &pose, 0).expect("renders").is_empty());
    assert!(
        DepthCamera {
            max_depth_m: 0.1,
            ..camera
        }
        .capture(&bvh, &pose, 0)
        .is_err()
    );
}

#[test]
fn look_at_uses_the_optical_convention() {
    let pose = look_at(&Point3::new(0.0, -2.0, 1.0), &Point3::new(0.0, 0.0, 1.0)).expect("valid");
    let r = pose.rotation;
    assert_relative_eq!(r * Vector3::z(), Vector3::y(), epsilon = 1e-12);
    assert_relative_eq!(r * Vector3::x(), Vector3::x(), epsilon = 1e-12);
    assert_relative_eq!(r * Vector3::y(), -Vector3::z(), epsilon = 1e-12);
    assert!(
        look_at(&Point3::origin(), &Point3::new(0.0, 0.0, 1.0)).is_none(),
        "vertical view has no right vector"
    );
}

#[test]
fn views_follow_the_papers_protocol() {
    let twin = DigitalTwin::mockup().expect("builds");
    let dense = twin.sample_cloud(2000.0, 1);
    let index = SpatialIndex::build(dense.points());
    let params = ViewSamplingParams::default();
    let set = sample_views(twin.partition(TaskMode::PickCage), &index, &params).expect("samples");
    assert_eq!(set.views.len(), 1200);
    assert_eq!(set.indices(ViewSplit::Train).len(), 960);
    assert_eq!(set.indices(ViewSplit::Test).len(), 240);
    let key = twin.partition(TaskMode::PickCage).key_eye;
    let n = set.views.len() as f64;
    let var: f64 = set
        .views
        .iter()
        .map(|v| (Point3::from(v.translation.vector) - key).norm_squared())
        .sum::<f64>()
        / (3.0 * n);
    assert!(
        (var.sqrt() - 0.2).abs() < 0.02,
        "position spread {}",
        var.sqrt()
    );
    for v in &set.views {
        let eye = Point3::from(v.translation.vector);
        assert!(index.nearest(&eye).expect("non-empty").distance_sq >= 0.49);
    }
    let again = sample_views(twin.partition(TaskMode::PickCage), &index, &params).expect("samples");
    assert_eq!(again, set);
}

#[test]
fn ood_corruption_moves_the_requested_fraction() {
    let cloud = crate::cloud::PointCloud::new(
        "s",
        (0..1000)
            .map(|i| Point3::new(f64::from(i), 0.0, 0.0))
            .collect(),
    );
    let params = OodParams {
        fraction: 0.3,
        ..OodParams::default()
    };
    let bad = corrupt_ood(&cloud, &params, 9);
    let moved = cloud
        .points()
        .iter()
        .zip(bad.points())
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(moved, 300);
    assert_eq!(corrupt_ood(&cloud, &params, 9), bad);
    assert_ne!(corrupt_ood(&cloud, &params, 10), bad);
}

#[test]
fn partitions_are_in_their_frames_and_registrable() {
    let twin = DigitalTwin::mockup().expect("builds");
    let bvh = twin.bvh().expect("bvh");
    for mode in TaskMode::ALL {
        let q = twin.partition_cloud(mode, &bvh).expect("renders");
        assert!(q.len() > 2000, "{mode}: {} points", q.len());
        assert!(q.normals().is_some());
        let p = twin.partition(mode);
        let half = p.crop.half_extents_m;
        for pt in q.points() {
            assert!(
                (0..3).all(|k| pt[k].abs() <= half[k] + 1e-9),
                "{mode}: {pt:?} outside the crop"
            );
        }
    }
}

#[test]
fn twin_roundtrips_through_files() {
    let twin = DigitalTwin::mockup().expect("builds");
    let dir = std::env::temp_dir().join(format!("spirit-twin-{}", std::process::id()));
    let written = export_twin(&twin, &dir).expect("writes");
    assert_eq!(written.len(), twin.parts.len() + 1);
    let back = load_twin(&dir).expect("reads");
    assert_eq!(back.parts.len(), twin.parts.len());
    for (a, b) in back.parts.iter().zip(&twin.parts) {
        assert_eq!(a.mesh, b.mesh);
    }
    for (a, b) in back.partitions.iter().zip(&twin.partitions) {
        assert_eq!(a.mode, b.mode);
        assert_relative_eq!(
            a.crop.half_extents_m,
            b.crop.half_extents_m,
            epsilon = 1e-12
        );
        assert_relative_eq!(a.key_eye, b.key_eye, epsilon = 1e-12);
    }
    // Corrupt inputs give errors that name the file.
    let manifest = dir.join("twin.json");
    let text = std::fs::read_to_string(&manifest).expect("reads");
    std::fs::write(&manifest, text.replace("\"version\": 1", "\"version\": 7")).expect("writes");
    let err = load_twin(&dir).expect_err("wrong version");
    assert!(
        err.to_string().contains("version 7") && err.to_string().contains("twin.json"),
        "{err}"
    );
    std::fs::write(&manifest, &text).expect("writes");
    let valve = dir.join("valve.ply");
    let bytes = std::fs::read(&valve).expect("reads");
    std::fs::write(&valve, &bytes[..bytes.len() / 2]).expect("writes");
    let err = load_twin(&dir).expect_err("truncated mesh");
    assert!(
        err.to_string().contains("valve.ply") && err.to_string().contains("truncated"),
        "{err}"
    );
    std::fs::write(
        &manifest,
        text.replace("\"file\": \"valve.ply\"", "\"file\": \"../valve.ply\""),
    )
    .expect("writes");
    assert!(load_twin(&dir).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

/// One mistake made in a manifest by hand.
type ManifestEdit = fn(&mut serde_json::Value);

/// A hand-written `twin.json` with a plausible-looking mistake is refused at load, naming the
/// manifest and the part or partition; a partition whose key view sees nothing inside its crop is
/// refused when its reference cloud is made, naming the mode. Before these checks the huge and
/// coincident values loaded silently, and an empty partition failed later as "target cloud has 0
/// points" without saying which twin or mode.
#[test]
fn hand_written_manifest_mistakes_are_named() {
    let twin = DigitalTwin::mockup().expect("builds");
    let dir = std::env::temp_dir().join(format!("spirit-twin-bad-{}", std::process::id()));
    export_twin(&twin, &dir).expect("writes");
    let manifest = dir.join("twin.json");
    let good: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).expect("reads")).expect("json");
    let cases: [(&str, ManifestEdit, &str); 8] = [
        (
            "huge half extent",
            |m| m["partitions"][0]["crop_half_extents"][0] = 1e300.into(),
            "crop_half_extents has 1e300",
        ),
        (
            "far origin",
            |m| m["partitions"][1]["partition_origin"][2] = (-2e4).into(),
            "partition_origin has -20000.0",
        ),
        (
            "huge yaw",
            |m| m["partitions"][0]["crop_yaw_rad"] = 1e9.into(),
            "crop_yaw_rad",
        ),
        (
            "key eye on target",
            |m| m["partitions"][0]["key_target"] = m["partitions"][0]["key_eye"].clone(),
            "key_eye and key_target are 0 m apart",
        ),
        (
            "zero half extent",
            |m| m["partitions"][0]["crop_half_extents"][1] = 0.0.into(),
            "half extents must be positive",
        ),
        (
            "duplicate part",
            |m| {
                let first = m["parts"][0].clone();
                m["parts"].as_array_mut().expect("array").push(first);
            },
            "two parts are named 'floor'",
        ),
        (
            "unnamed part",
            |m| m["parts"][0]["name"] = " ".into(),
            "part 0 has no name",
        ),
        (
            "missing mode",
            |m| {
                m["partitions"].as_array_mut().expect("array").pop();
            },
            "needs exactly one partition for mode",
        ),
    ];
    for (what, edit, expected) in cases {
        let mut m = good.clone();
        edit(&mut m);
        std::fs::write(&manifest, m.to_string()).expect("writes");
        let err = load_twin(&dir).expect_err(what).to_string();
        assert!(
            err.contains("twin.json") && err.contains(expected),
            "{what}: {err}"
        );
    }
    // A mesh file that is a directory: the I/O error names the path once, also in a chain.
    let mut m = good.clone();
    m["parts"][0]["file"] = ".".into();
    std::fs::write(&manifest, m.to_string()).expect("writes");
    let err = anyhow::Error::from(load_twin(&dir).expect_err("a directory"));
    let chain = format!("{err:#}");
    assert_eq!(
        chain.matches(&*dir.display().to_string()).count(),
        1,
        "{chain}"
    );
    // A crop far from every surface loads (it is well-formed) but gives no reference cloud.
    let mut m = good;
    m["partitions"][0]["crop_center"] = serde_json::json!([100.0, 100.0, 100.0]);
    std::fs::write(&manifest, m.to_string()).expect("writes");
    let far = load_twin(&dir).expect("well-formed");
    let mode = far.partitions[0].mode;
    let bvh = far.bvh().expect("bvh");
    let err = far.partition_cloud(mode, &bvh).expect_err("sees nothing");
    assert!(
        matches!(err, TwinError::SparsePartition { points: 0, .. })
            && err.to_string().contains(&format!("partition '{mode}'")),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
