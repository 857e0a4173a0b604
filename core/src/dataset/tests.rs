use super::format::{decode, encode};
use super::*;
use crate::cloud::{SpatialIndex, voxel_downsample};
use crate::eval::registration::TWIN_DENSITY_PER_M2;
use crate::twin::DigitalTwin;

fn small(mode: TaskMode) -> ModeDataset {
    let twin = DigitalTwin::mockup().expect("twin");
    let bvh = twin.bvh().expect("bvh");
    let dense = twin.sample_cloud(TWIN_DENSITY_PER_M2, 1);
    let index = SpatialIndex::build(dense.points());
    let mut params = DatasetParams::default();
    params.views.count = 20;
    params.views.seed = 5;
    params.validation_every = 4;
    build_mode(&twin, &bvh, &index, mode, &params).expect("dataset")
}

use crate::task_mode::TaskMode;

#[test]
fn a_small_dataset_round_trips_and_is_deterministic() {
    let a = small(TaskMode::GraspValve);
    assert_eq!(a.samples.len(), 20, "every view sees the valve");
    assert_eq!(a.header.counts.iter().sum::<usize>(), 20);
    assert!(
        a.header.counts.iter().all(|&c| c > 0),
        "{:?}",
        a.header.counts
    );
    let bytes = encode(&a).expect("encode");
    let back = decode(&bytes).expect("decode");
    assert_eq!(back.header, a.header);
    assert_eq!(back.samples.len(), a.samples.len());
    for (x, y) in back.samples.iter().zip(&a.samples) {
        assert_eq!(x.split, y.split);
        assert_eq!(
            x.points_in_sensor, y.points_in_sensor,
            "points are stored exactly"
        );
        for (p, q) in [
            (&x.partition_from_sensor, &y.partition_from_sensor),
            (&x.world_from_sensor, &y.world_from_sensor),
        ] {
            // Poses go through a rotation matrix: equal to rounding.
            let d = (p.to_homogeneous() - q.to_homogeneous()).abs().max();
            assert!(d < 1e-12, "pose changed by {d}");
        }
    }
    let again = encode(&small(TaskMode::GraspValve)).expect("encode");
    assert!(again == bytes, "the same seed gives the same bytes");
}

#[test]
fn the_ground_truth_puts_each_cloud_on_the_partition() {
    // Independent of how the truth was computed: the cloud moved by partition_from_sensor must
    // lie on the twin's partition cloud (ray-cast separately, in the partition frame).
    let twin = DigitalTwin::mockup().expect("twin");
    let bvh = twin.bvh().expect("bvh");
    let target = twin
        .partition_cloud(TaskMode::PickCage, &bvh)
        .expect("partition");
    let target = voxel_downsample(&target, 0.01).expect("voxel");
    let index = SpatialIndex::build(target.points());
    let data = small(TaskMode::PickCage);
    for s in data.samples.iter().take(5) {
        let mut near = 0;
        for p in &s.points_in_sensor {
            let q = s.partition_from_sensor * p.cast::<f64>();
            let d = index
                .knn(&q, 1)
                .first()
                .map_or(f64::INFINITY, |n| n.distance_sq.sqrt());
            if d < 0.05 {
                near += 1;
            }
        }
        let frac = f64::from(near) / s.points_in_sensor.len() as f64;
        // The sensor also sees the pipe and floor outside the partition's crop.
        assert!(
            frac > 0.3,
            "only {frac:.2} of the points land on the partition"
        );
    }
}

#[test]
fn another_version_a_bad_magic_and_a_cut_file_are_named() {
    let bytes = encode(&small(TaskMode::TurnValve)).expect("encode");
    let mut v2 = bytes.clone();
    v2[8..12].copy_from_slice(&2u32.to_le_bytes());
    assert_eq!(
        decode(&v2),
        Err(DatasetError::Version {
            found: 2,
            expected: 1
        })
    );
    assert!(matches!(
        decode(b"PLY\nformat"),
        Err(DatasetError::Magic { .. })
    ));
    for cut in [10, 40, bytes.len() / 2, bytes.len() - 3] {
        let e = decode(&bytes[..cut]).expect_err("a cut file");
        let text = e.to_string();
        assert!(
            matches!(e, DatasetError::Truncated { .. }),
            "cut at {cut}: {text}"
        );
        assert!(text.contains("truncated"), "{text}");
    }
    let mut extra = bytes.clone();
    extra.push(0);
    assert!(matches!(decode(&extra), Err(DatasetError::Invalid { .. })));
    let mut nan = bytes;
    let at = nan.len() - 8 - 4;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(matches!(decode(&nan), Err(DatasetError::Invalid { .. })));
}

#[test]
fn header_counts_that_the_file_cannot_hold_are_refused_before_allocating() {
    // Issue #15: [usize::MAX, 1, 0] overflowed the sum; [1e12, 0, 0] reserved ~1.4e14 bytes.
    let bytes = encode(&small(TaskMode::GraspValve)).expect("encode");
    let hlen = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[16..16 + hlen]).expect("json");
    let with_counts = |counts: serde_json::Value| {
        let mut h = header.clone();
        h["counts"] = counts;
        let json = serde_json::to_vec(&h).expect("json");
        let mut out = bytes[..12].to_vec();
        out.extend_from_slice(&u32::try_from(json.len()).expect("small").to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&bytes[16 + hlen..]);
        out
    };
    let overflow = with_counts(serde_json::json!([usize::MAX, 1, 0]));
    let e = decode(&overflow).expect_err("overflow");
    assert!(e.to_string().contains("overflow"), "{e}");
    let huge = with_counts(serde_json::json!([1_000_000_000_000u64, 0, 0]));
    let e = decode(&huge).expect_err("too many samples");
    assert!(
        matches!(e, DatasetError::Truncated { .. }) && e.to_string().contains("at most"),
        "{e}"
    );
    // The unmodified header still reads.
    assert!(decode(&with_counts(header["counts"].clone())).is_ok());
}
