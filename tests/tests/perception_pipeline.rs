//! The perception chain as the runtime will use it: the twin renders a live view of each task
//! mode, the mode's partition is prepared once, and partitioned RANSAC + ICP localises the sensor.

use nalgebra::{Isometry3, Point3};
use spirit_core::eval::registration::{EvalSetup, Scope};
use spirit_core::lie::{rotation_angle_between, translation_between};
use spirit_core::registration::CloudRole;
use spirit_core::registration::pipeline::{
    Method, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use spirit_core::twin::{DepthCamera, DigitalTwin, OodParams, TaskMode};

fn setup() -> EvalSetup {
    EvalSetup::new(
        DigitalTwin::mockup().expect("twin builds"),
        PipelineParams::for_voxel(0.05),
        DepthCamera::default(),
    )
    .expect("targets prepare")
}

/// A scene's sensor cloud prepared as the runtime prepares it (normals facing the sensor, FPFH).
fn prepared_source(
    setup: &EvalSetup,
    scene: &spirit_core::eval::registration::RegistrationScene,
) -> PreparedCloud {
    let mut timings = StageTimings::default();
    PreparedCloud::prepare(
        &scene.source,
        CloudRole::Source,
        &setup.params,
        &Point3::origin(),
        true,
        &mut timings,
    )
    .expect("source prepares")
}

fn localise(
    setup: &EvalSetup,
    scene: &spirit_core::eval::registration::RegistrationScene,
) -> (Isometry3<f64>, Isometry3<f64>, f64) {
    let (target, truth) = setup.target_and_truth(scene, Scope::Partitioned);
    let source = prepared_source(setup, scene);
    let out = register_prepared(
        &source,
        target,
        &Isometry3::identity(),
        Method::RansacIcp,
        &setup.params,
    )
    .expect("registers");
    let cov = out.result.covariance.expect("covariance formed");
    (out.result.target_from_source, truth, cov.trace())
}

#[test]
fn every_task_mode_localises_within_two_degrees_and_three_centimetres() {
    let setup = setup();
    let scenes = setup.scenes(8, None, 11).expect("scenes render");
    assert_eq!(
        scenes
            .iter()
            .filter(|s| s.mode == TaskMode::PlaceCage)
            .count(),
        2
    );
    for scene in &scenes {
        let (pose, truth, _) = localise(&setup, scene);
        let rot = rotation_angle_between(&pose, &truth).to_degrees();
        let trans = translation_between(&pose, &truth);
        assert!(
            rot < 2.0 && trans < 0.03,
            "{} view {}: {rot:.2}° {trans:.3} m",
            scene.mode,
            scene.view_index
        );
    }
}

#[test]
fn ood_corruption_inflates_the_geometric_covariance() {
    // The learning-free covariance must at least notice the paper's OOD corruption: half the
    // points displaced by up to 0.25 m ± 0.5 m leave far larger residuals.
    let setup = setup();
    let clean = setup.scenes(4, None, 3).expect("scenes");
    let corrupted = setup
        .scenes(4, Some(&OodParams::default()), 3)
        .expect("scenes");
    for (c, o) in clean.iter().zip(&corrupted) {
        let (_, _, clean_trace) = localise(&setup, c);
        let (_, _, ood_trace) = localise(&setup, o);
        assert!(
            ood_trace > clean_trace,
            "{}: OOD tr Σ {ood_trace:.3e} vs clean {clean_trace:.3e}",
            c.mode
        );
    }
}

#[test]
fn fgr_registers_a_sparse_partition_view_that_the_ratio_test_alone_rejects() {
    // Scene 67 of `spirit eval registration --seed 7`: a place_cage view at 5 cm voxels, where
    // Open3D's tuple test (edge lengths within 5 %) kept no triple of matches and FGR failed
    // outright (issue #19, one of the "errors"). Voxel-sized edges are ±1 voxel long, so the
    // tuple test now also accepts edges that agree to a voxel.
    let setup = setup();
    let scenes = setup.scenes(68, None, 7).expect("scenes render");
    let scene = &scenes[67];
    assert_eq!(scene.mode, TaskMode::PlaceCage);
    let (target, truth) = setup.target_and_truth(scene, Scope::Partitioned);
    let source = prepared_source(&setup, scene);
    let mut ratio_only = setup.params;
    ratio_only.fgr.tuple_tolerance_m = 0.0;
    let identity = Isometry3::identity();
    // Ratio-only: no tuple among the chosen matches, and the other set's tuples (the fallback)
    // lead FGR astray.
    if let Ok(o) = register_prepared(&source, target, &identity, Method::FgrIcp, &ratio_only) {
        let pose = o.result.target_from_source;
        assert!(
            rotation_angle_between(&pose, &truth).to_degrees() > 5.0
                || translation_between(&pose, &truth) > 0.1,
            "the case no longer shows the ratio test's failure"
        );
    }
    let out = register_prepared(&source, target, &identity, Method::FgrIcp, &setup.params)
        .expect("FGR finds consistent tuples");
    let pose = out.result.target_from_source;
    let (rot, trans) = (
        rotation_angle_between(&pose, &truth).to_degrees(),
        translation_between(&pose, &truth),
    );
    assert!(rot < 2.0 && trans < 0.03, "{rot:.2}° {trans:.3} m");
}
