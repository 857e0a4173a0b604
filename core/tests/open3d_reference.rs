//! spirit's FPFH and point-to-plane ICP against Open3D 0.20 on the same twin sample
//! (fixture made by `fixtures/make_open3d_reference.py`; normals are given, so only the
//! algorithms are compared).

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use spirit_core::cloud::{PointCloud, SpatialIndex};
use spirit_core::features::{FpfhParams, compute_fpfh};
use spirit_core::lie::{isometry_from_matrix, rotation_angle_between, translation_between};
use spirit_core::registration::{IcpParams, IcpVariant, icp};

#[derive(serde::Deserialize)]
struct Reference {
    voxel: f64,
    target_points: Vec<[f64; 3]>,
    target_normals: Vec<[f64; 3]>,
    target_fpfh: Vec<Vec<f64>>,
    source_points: Vec<[f64; 3]>,
    icp_init: Vec<f64>,
    icp_max_distance: f64,
    icp_transformation: Vec<f64>,
    icp_fitness: f64,
    truth: Vec<f64>,
}

fn load() -> Reference {
    serde_json::from_str(include_str!("fixtures/open3d_reference.json")).expect("fixture parses")
}

fn pose(v: &[f64]) -> Isometry3<f64> {
    isometry_from_matrix(&Matrix4::from_row_slice(v)).expect("rigid")
}

fn target_cloud(r: &Reference) -> PointCloud {
    PointCloud::from_parts(
        "target",
        r.target_points.iter().map(|p| Point3::from(*p)).collect(),
        Some(r.target_normals.iter().map(|n| Vector3::from(*n)).collect()),
        None,
    )
    .expect("lengths match")
}

#[test]
fn fpfh_matches_open3d_bin_for_bin() {
    let r = load();
    let cloud = target_cloud(&r);
    let index = SpatialIndex::build(cloud.points());
    let ours = compute_fpfh(
        &cloud,
        &index,
        FpfhParams {
            radius_m: 5.0 * r.voxel,
            max_nn: 100,
        },
    )
    .expect("normals");
    assert_eq!(ours.len(), r.target_fpfh.len());
    // Two decisions in the pair features are ill-conditioned, and their outcome depends on the
    // rounding order inside a dot product (Eigen's vs nalgebra's):
    // - θ = atan2(w·n₂, u·n₂) is ±π for antiparallel normals (both faces of a thin board), where
    //   the sign of a zero picks bin 0 or bin 10 — the same angle. Those two bins are compared by
    //   their sum.
    // - which point is the frame's source, `acos|a₁| > acos|a₂|`, ties for symmetric pairs and
    //   flips φ's sign (φ-bins 2 ↔ 8). One flipped pair moves at most 100/(k−1) of SPFH mass
    //   and far less after FPFH's distance weighting.
    // So: nearly every point must match bin for bin, and no point may differ by more than a
    // couple of flipped pairs' worth (L1 ≤ 5 of its 600; measured: 84 % identical, worst 2.22 = one
    // pair of a 91-point neighbourhood). A different neighbourhood, binning or
    // weighting would break both.
    let mut exact = 0;
    let mut worst_l1 = 0.0f64;
    for (a, b) in ours.iter().zip(&r.target_fpfh) {
        let a: Vec<f64> = a.iter().map(|&x| f64::from(x)).collect();
        let mut l1 = (a[0] + a[10] - b[0] - b[10]).abs();
        let mut max = l1;
        for k in (1..10).chain(11..33) {
            l1 += (a[k] - b[k]).abs();
            max = max.max((a[k] - b[k]).abs());
        }
        exact += usize::from(max < 1e-3);
        worst_l1 = worst_l1.max(l1);
    }
    let fraction = exact as f64 / ours.len() as f64;
    eprintln!(
        "{:.1} % of descriptors identical to Open3D's, largest L1 difference {worst_l1:.3}",
        100.0 * fraction
    );
    assert!(
        fraction > 0.8,
        "only {:.1} % of descriptors match Open3D bin for bin",
        100.0 * fraction
    );
    assert!(
        worst_l1 <= 5.0,
        "a descriptor differs from Open3D's by L1 = {worst_l1}"
    );
}

#[test]
fn point_to_plane_icp_matches_open3d() {
    let r = load();
    let target = target_cloud(&r);
    let index = SpatialIndex::build(target.points());
    let source: Vec<Point3<f64>> = r.source_points.iter().map(|p| Point3::from(*p)).collect();
    let out = icp(
        &source,
        target.points(),
        target.normals(),
        &index,
        &pose(&r.icp_init),
        &IcpParams::new(r.icp_max_distance, IcpVariant::PointToPlane),
    )
    .expect("converges");
    let theirs = pose(&r.icp_transformation);
    let truth = pose(&r.truth);
    let ours_err = rotation_angle_between(&out.result.target_from_source, &truth).to_degrees();
    let theirs_err = rotation_angle_between(&theirs, &truth).to_degrees();
    // Same data, same cost: the same minimum within a small fraction of a degree / millimetre,
    // and an error no worse than Open3D's.
    // Same data and cost, different parameterisation of the Gauss–Newton step (Open3D left-
    // multiplies T by exp(ξ), spirit perturbs in DESIGN §2 coordinates), so the two can settle in
    // neighbouring local minima of the piecewise nearest-neighbour cost. Measured: Open3D's end
    // pose has a 12 % lower point-to-plane cost but is 0.077° from the truth, ours 0.028° (ours
    // is a true fixed point: 60 more iterations do not move it). What must hold is an error no
    // worse than Open3D's and a pose in the same basin.
    eprintln!(
        "ours {ours_err:.4}° after {} iterations; Open3D {theirs_err:.4}°",
        out.result.iterations
    );
    assert!(
        ours_err <= theirs_err + 0.01,
        "ours {ours_err}° vs Open3D {theirs_err}°"
    );
    assert!(rotation_angle_between(&out.result.target_from_source, &theirs).to_degrees() < 0.5);
    assert!(translation_between(&out.result.target_from_source, &theirs) < 0.01);
    assert!((out.result.fitness - r.icp_fitness).abs() < 0.01);
}
