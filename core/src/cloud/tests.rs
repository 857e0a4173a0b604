use approx::assert_relative_eq;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::ply::{PlyData, PlyError, PlyFormat, parse_ply, to_ply_bytes};
use super::*;

fn random_points(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.5..0.5),
            )
        })
        .collect()
}

#[test]
fn non_finite_points_are_dropped_and_counted() {
    let pts = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(f64::NAN, 0.0, 0.0),
        Point3::new(1.0, f64::INFINITY, 0.0),
        Point3::new(1.0, 2.0, 3.0),
    ];
    let cloud = PointCloud::new("sensor", pts);
    assert_eq!(cloud.len(), 2);
    assert_eq!(cloud.non_finite_dropped(), 2);
    let normals = vec![Vector3::z(), Vector3::new(f64::NAN, 0.0, 0.0)];
    let with = cloud.with_normals(normals).expect("lengths match");
    assert_eq!(with.len(), 1);
    assert_eq!(with.non_finite_dropped(), 3);
    let err = PointCloud::from_parts("s", vec![Point3::origin()], Some(vec![]), None)
        .expect_err("length mismatch");
    assert!(matches!(
        err,
        CloudError::LengthMismatch {
            attribute: "normals",
            expected: 1,
            got: 0
        }
    ));
}

#[test]
fn voxel_downsample_gives_per_voxel_centroids() {
    // Two voxels of 1 m: points at 0.1/0.3 average to 0.2, points at 1.2/1.6 to 1.4.
    let pts = vec![
        Point3::new(0.1, 0.1, 0.1),
        Point3::new(1.2, 0.5, 0.5),
        Point3::new(0.3, 0.3, 0.3),
        Point3::new(1.6, 0.5, 0.5),
    ];
    let colors = vec![[0, 0, 0], [10, 10, 10], [100, 100, 100], [30, 30, 30]];
    let cloud = PointCloud::from_parts("w", pts, None, Some(colors)).expect("valid");
    let down = voxel_downsample(&cloud, 1.0).expect("valid voxel");
    assert_eq!(down.len(), 2);
    assert_relative_eq!(
        down.points()[0],
        Point3::new(0.2, 0.2, 0.2),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        down.points()[1],
        Point3::new(1.4, 0.5, 0.5),
        epsilon = 1e-12
    );
    assert_eq!(down.colors().expect("kept")[0], [50, 50, 50]);
    // negative coordinates use floor, not truncation: -0.1 and 0.1 are in different voxels
    let cloud = PointCloud::new(
        "w",
        vec![Point3::new(-0.1, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0)],
    );
    assert_eq!(voxel_downsample(&cloud, 1.0).expect("valid").len(), 2);
    assert!(matches!(
        voxel_downsample(&cloud, 0.0),
        Err(CloudError::InvalidParameter { .. })
    ));
    assert!(matches!(
        voxel_downsample(&cloud, f64::NAN),
        Err(CloudError::InvalidParameter { .. })
    ));
}

#[test]
fn voxel_downsample_is_deterministic_and_bounded() {
    let cloud = PointCloud::new("w", random_points(20_000, 3));
    let a = voxel_downsample(&cloud, 0.1).expect("valid");
    let b = voxel_downsample(&cloud, 0.1).expect("valid");
    assert_eq!(a, b);
    // 20 × 20 × 10 voxels at most
    assert!(a.len() <= 4000 && a.len() > 3000, "{}", a.len());
}

#[test]
fn kdtree_matches_brute_force() {
    let pts = random_points(5000, 1);
    let index = SpatialIndex::build(&pts);
    for q in random_points(200, 2) {
        let tree = index.knn(&q, 30);
        let brute = brute_force_knn(&pts, &q, 30);
        assert_eq!(tree.len(), 30);
        for (t, b) in tree.iter().zip(&brute) {
            assert_relative_eq!(t.distance_sq, b.distance_sq, epsilon = 1e-15);
        }
        let nn = index.nearest(&q).expect("non-empty");
        assert_relative_eq!(nn.distance_sq, brute[0].distance_sq, epsilon = 1e-15);
        // hybrid: the ≤ 30 nearest within 0.1 m are exactly the brute-force ones inside the radius
        let within = index.knn_within(&q, 0.1, 30);
        let expected: Vec<_> = brute.iter().filter(|n| n.distance_sq < 0.01).collect();
        assert_eq!(within.len(), expected.len());
        assert!(
            within
                .windows(2)
                .all(|w| w[0].distance_sq <= w[1].distance_sq)
        );
    }
}

#[test]
fn kdtree_handles_empty_and_small_sets() {
    let empty = SpatialIndex::build(&[]);
    assert!(empty.nearest(&Point3::origin()).is_none());
    assert!(empty.knn(&Point3::origin(), 5).is_empty());
    let two = SpatialIndex::build(&[Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
    assert_eq!(two.knn(&Point3::origin(), 10).len(), 2);
}

#[test]
fn normals_of_a_noisy_plane_face_the_sensor() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pts: Vec<_> = (0..2000)
        .map(|_| {
            Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1e-3..1e-3),
            )
        })
        .collect();
    let cloud = PointCloud::new("w", pts);
    let index = SpatialIndex::build(cloud.points());
    let params = NormalsParams {
        radius_m: 0.2,
        max_nn: 30,
    };
    let below =
        estimate_normals(&cloud, &index, params, &Point3::new(0.0, 0.0, -3.0)).expect("valid");
    assert!(
        below.iter().all(|n| n.z < -0.99),
        "normals flip toward a sensor below the plane"
    );
    let above =
        estimate_normals(&cloud, &index, params, &Point3::new(0.0, 0.0, 3.0)).expect("valid");
    assert!(above.iter().all(|n| n.z > 0.99));
}

#[test]
fn normals_of_a_sphere_are_radial() {
    // A sphere seen from its centre: every normal points inward, along −p.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let pts: Vec<_> = (0..4000)
        .map(|_| {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            Point3::from(v.normalize())
        })
        .collect();
    let cloud = PointCloud::new("w", pts);
    let index = SpatialIndex::build(cloud.points());
    let normals = estimate_normals(
        &cloud,
        &index,
        NormalsParams {
            radius_m: 0.15,
            max_nn: 30,
        },
        &Point3::origin(),
    )
    .expect("valid");
    for (p, n) in cloud.points().iter().zip(&normals) {
        assert!(n.dot(&-p.coords) > 0.98, "normal {n:?} at {p:?}");
    }
}

#[test]
fn crop_box_keeps_inside_points() {
    let cloud = PointCloud::new("w", random_points(1000, 4));
    let rotated = CropBox {
        frame_from_box: Isometry3::new(Vector3::new(0.2, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.5)),
        half_extents_m: Vector3::new(0.3, 0.2, 1.0),
    };
    let kept = rotated.crop(&cloud);
    let expected = cloud
        .points()
        .iter()
        .filter(|p| {
            let q = rotated.frame_from_box.inverse() * *p;
            q.x.abs() <= 0.3 && q.y.abs() <= 0.2 && q.z.abs() <= 1.0
        })
        .count();
    assert_eq!(kept.len(), expected);
    assert!(expected > 50);
}

fn sample_ply() -> PlyData {
    PlyData {
        points: vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.5, -2.25, 3.125),
            Point3::new(0.1, 0.2, 0.3),
        ],
        normals: Some(vec![Vector3::z(), Vector3::x(), Vector3::y()]),
        colors: Some(vec![[255, 0, 0], [0, 255, 0], [1, 2, 3]]),
        triangles: vec![[0, 1, 2]],
    }
}

#[test]
fn ply_roundtrips_in_both_encodings() {
    let data = sample_ply();
    for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
        let back = parse_ply(&to_ply_bytes(&data, format)).expect("own output parses");
        assert_eq!(back, data, "{format:?}");
    }
}

#[test]
fn ply_reads_foreign_float_files_with_quads_and_extra_properties() {
    let text = "ply\r\nformat ascii 1.0\r\ncomment from elsewhere\r\nelement vertex 4\r\nproperty float x\r\nproperty float y\r\n\
property float z\r\nproperty float intensity\r\nproperty float red\r\nproperty float green\r\nproperty float blue\r\n\
element face 1\r\nproperty list uchar int vertex_index\r\nend_header\r\n\
0 0 0 7 1 0 0\r\n1 0 0 7 0 1 0\r\n1 1 0 7 0 0 1\r\n0 1 0 7 0.5 0.5 0.5\r\n4 0 1 2 3\r\n";
    let data = parse_ply(text.as_bytes()).expect("valid file");
    assert_eq!(data.points.len(), 4);
    assert_eq!(data.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(data.colors.expect("has rgb")[3], [128, 128, 128]);
    assert!(data.normals.is_none());
}

#[test]
fn ply_reports_truncation_and_corruption() {
    let full = to_ply_bytes(&sample_ply(), PlyFormat::BinaryLittleEndian);
    let cut = &full[..full.len() - 30];
    match parse_ply(cut) {
        Err(PlyError::Truncated {
            element,
            declared: 3,
            read,
        }) => {
            assert_eq!(element, "vertex");
            assert_eq!(read, 2);
        }
        other => panic!("expected truncation, got {other:?}"),
    }
    assert!(matches!(
        parse_ply(b"PLY\n"),
        Err(PlyError::Header { line: 1, .. })
    ));
    assert!(matches!(
        parse_ply(b"ply\nformat ascii 1.0\nelement vertex 1\n"),
        Err(PlyError::Header { .. })
    ));
    let big_endian = b"ply\nformat binary_big_endian 1.0\nend_header\n";
    assert!(matches!(
        parse_ply(big_endian),
        Err(PlyError::Header { line: 2, .. })
    ));
    let bad_value = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 two 3\n";
    assert!(matches!(
        parse_ply(bad_value),
        Err(PlyError::Body { row: 0, .. })
    ));
    let bad_face = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 0 5\n";
    assert!(matches!(
        parse_ply(bad_face),
        Err(PlyError::FaceIndex {
            face: 0,
            index: 5,
            vertices: 1
        })
    ));
    // A huge declared count on a tiny file is a truncation, not an allocation failure.
    let liar = b"ply\nformat binary_little_endian 1.0\nelement vertex 999999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    assert!(matches!(
        parse_ply(liar),
        Err(PlyError::Truncated { read: 0, .. })
    ));
    // Issue #15: an element with no properties and a count of 2^64 − 1 looped ~forever.
    for format in ["ascii", "binary_little_endian"] {
        let empty_rows = format!(
            "ply\nformat {format} 1.0\nelement junk 18446744073709551615\nelement vertex 0\n\
             property float x\nproperty float y\nproperty float z\nend_header\n"
        );
        let data = parse_ply(empty_rows.as_bytes()).expect("nothing to read in the junk rows");
        assert!(data.points.is_empty(), "{format}");
    }
}

#[test]
fn ply_nan_points_are_dropped_by_the_cloud() {
    let text = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\nnan 0 0\n1 1 inf\n";
    let data = parse_ply(text).expect("parses");
    let cloud = PointCloud::from_parts("f", data.points, data.normals, data.colors).expect("valid");
    assert_eq!((cloud.len(), cloud.non_finite_dropped()), (1, 2));
}

#[test]
fn nearest_tree_matches_brute_force_including_duplicates_and_planes() {
    let mut clouds = vec![random_points(3000, 11)];
    // a plane (every point shares z) and heavy duplication
    clouds.push(
        (0..2000)
            .map(|i| Point3::new(f64::from(i % 50) * 0.02, f64::from(i / 50) * 0.02, 0.0))
            .collect(),
    );
    let mut dup = vec![Point3::new(0.5, 0.5, 0.5); 40];
    dup.extend(random_points(30, 12));
    clouds.push(dup);
    // A dense cluster far from one outlier: the cluster shares one Morton cell, so the tree
    // splits it by medians.
    let mut dense: Vec<Point3<f64>> = random_points(2000, 14)
        .into_iter()
        .map(|p| Point3::from(p.coords * 0.3 + Vector3::repeat(0.35)))
        .collect();
    dense.push(Point3::new(1e4, -1e4, 1e4));
    clouds.push(dense);
    for pts in clouds {
        let tree = NearestTree::build(&pts);
        for q in random_points(300, 13) {
            let brute = brute_force_knn(&pts, &q, 2);
            let [a, b] = tree.nearest_two(&q);
            assert_relative_eq!(
                a.expect("non-empty").distance_sq,
                brute[0].distance_sq,
                epsilon = 1e-15
            );
            assert_relative_eq!(
                b.expect("two points").distance_sq,
                brute[1].distance_sq,
                epsilon = 1e-15
            );
            assert_relative_eq!(
                tree.nearest(&q).expect("non-empty").distance_sq,
                brute[0].distance_sq,
                epsilon = 1e-15
            );
            // A bound returns exactly the brute-force neighbours strictly inside it.
            let bound = 0.05;
            let [c, d] = tree.nearest_k_within::<2>(&q, bound);
            let inside: Vec<_> = brute
                .iter()
                .filter(|n| n.distance_sq < bound * bound)
                .collect();
            assert_eq!(c.is_some(), !inside.is_empty());
            assert_eq!(d.is_some(), inside.len() > 1);
        }
    }
    assert!(NearestTree::build(&[]).nearest(&Point3::origin()).is_none());
    let one = NearestTree::build(&[Point3::origin()]);
    assert!(one.nearest_two(&Point3::origin())[1].is_none());
}

#[test]
fn the_occupancy_grid_holds_the_cells_next_to_the_points() {
    use super::OccupancyGrid;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let points: Vec<Point3<f64>> = (0..500)
        .map(|_| {
            Point3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                0.0,
            )
        })
        .collect();
    let cell = 0.05;
    let grid = OccupancyGrid::build(&points, cell).expect("grid");
    assert!((grid.cell_m() - cell).abs() < 1e-12);
    let index = SpatialIndex::build(&points);
    for _ in 0..5_000 {
        let q = Point3::new(
            rng.random_range(-1.3..1.3),
            rng.random_range(-1.3..1.3),
            rng.random_range(-0.2..0.2),
        );
        let d = index.nearest(&q).expect("nearest").distance_sq.sqrt();
        // Within a cell of a point: always near; beyond two cells' diagonal: never.
        if d < cell {
            assert!(grid.is_near(&q), "{q:?} is {d} m from a point");
        }
        if d > 2.0 * 3f64.sqrt() * cell {
            assert!(!grid.is_near(&q), "{q:?} is {d} m from every point");
        }
    }
    assert!(!grid.is_near(&Point3::new(f64::NAN, 0.0, 0.0)));
    assert!(!grid.is_near(&Point3::new(1e9, 0.0, 0.0)));
    assert!(OccupancyGrid::build(&[], cell).is_none());
    assert!(OccupancyGrid::build(&points, 0.0).is_none());
    assert!(OccupancyGrid::build(&points, f64::NAN).is_none());
    // An extent too large for 2²⁸ cells gets coarser cells instead of failing.
    let far = [Point3::origin(), Point3::new(1e4, 1e4, 1e3)];
    let coarse = OccupancyGrid::build(&far, 0.01).expect("coarse grid");
    assert!(coarse.cell_m() > 1.0 && coarse.is_near(&far[1]));
}
