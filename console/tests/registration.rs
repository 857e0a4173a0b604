//! The registered cloud is the cloud its estimate was computed from (issue #14: a newer cloud
//! under an older estimate was drawn visibly off the twin).

mod support;

use nalgebra::{Isometry3, Matrix6, Point3, Vector3};
use spirit_console::model::{EstimateView, SceneState};
use spirit_core::authority::EstimateInput;
use spirit_core::cloud::PointCloud;
use spirit_core::msg::convert::ReceivedEstimate;
use spirit_core::task_mode::TaskMode;

fn cloud(stamp_ns: i64, x: f64) -> PointCloud {
    PointCloud::new("sensor", vec![Point3::new(x, 0.0, 1.0); 3]).with_stamp_ns(stamp_ns)
}

fn estimate(stamp_ns: i64, error: Option<&str>) -> EstimateView {
    EstimateView::new(ReceivedEstimate {
        input: EstimateInput {
            stamp_ns,
            mode: TaskMode::GraspValve,
            covariance: Matrix6::identity() * 1e-6,
            perception_error: error.map(str::to_string),
        },
        partition_from_sensor: Isometry3::translation(0.1, 0.0, 0.0),
        method: "ransac+icp".into(),
        latency_ns: 30_000_000,
    })
}

#[test]
fn an_estimate_registers_its_own_cloud_not_the_newest() {
    let mut scene = SceneState::new(support::twin());
    scene.set_cloud(cloud(100, 1.0));
    scene.set_cloud(cloud(200, 2.0));
    // The estimate of the cloud stamped 100 arrives after the cloud stamped 200.
    scene.set_estimate(estimate(100, None));
    let (registered, _) = scene.aligned_placement().expect("its cloud is known");
    assert_eq!(registered.stamp_ns(), 100);
    assert_eq!(registered.points()[0].coords, Vector3::new(1.0, 0.0, 1.0));
    // The sensor view still shows the newest cloud.
    assert_eq!(scene.cloud.as_ref().map(|c| c.stamp_ns()), Some(200));
    // An estimate whose cloud was never seen: nothing drawn registered.
    scene.set_estimate(estimate(150, None));
    assert!(scene.aligned_placement().is_none());
    // It arrives late (a reordered link): now it is drawn.
    scene.set_cloud(cloud(150, 1.5));
    assert_eq!(
        scene.aligned_placement().map(|(c, _)| c.stamp_ns()),
        Some(150)
    );
    // A failed registration has no pose: nothing drawn registered.
    scene.set_cloud(cloud(300, 3.0));
    scene.set_estimate(estimate(300, Some("zero correspondences")));
    assert!(scene.aligned_placement().is_none());
}
