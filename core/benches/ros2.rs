//! ROS 2 CDR throughput and the ROS path's cost over the native one (issue #17: ≥ 1 GB/s for
//! 100k-point clouds; ≤ 1 ms added per cloud → estimate): `cargo bench -p spirit-core --bench ros2`.
//!
//! Native path: `foxglove.PointCloud` protobuf decoded and converted into a `PointCloud`, the
//! estimate encoded as `spirit.v1.Estimate`. ROS path: `sensor_msgs/PointCloud2` CDR decoded into
//! the same `PointCloud` (float32 x/y/z, 16-byte points as drivers pad them; and float64), the
//! estimate encoded as `geometry_msgs/PoseWithCovarianceStamped`. Registration is the same on
//! both and is not timed. Clouds are a seeded surface with depth noise.

use std::time::Instant;

use nalgebra::{Isometry3, Matrix6, Point3};
use prost::Message as _;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use spirit_core::cloud::PointCloud;
use spirit_core::msg::cloud::{cloud_from_foxglove, cloud_to_foxglove};
use spirit_core::msg::convert::{EstimateFields, estimate_to_wire};
use spirit_core::ros2::cdr::CdrWriter;
use spirit_core::ros2::msgs::{
    Header, PoseWithCovarianceStamped, decode_point_cloud2, encode_point_cloud2,
};
use spirit_core::task_mode::TaskMode;

const POINTS: usize = 100_000;
const REPS: usize = 40;

fn surface() -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noise = Normal::new(0.0, 0.002).expect("valid");
    (0..POINTS)
        .map(|i| {
            let (u, v) = ((i % 400) as f64 / 400.0, (i / 400) as f64 / 250.0);
            Point3::new(
                u - 0.5,
                v - 0.5,
                1.5 + 0.2 * (u * 6.0).sin() + noise.sample(&mut rng),
            )
        })
        .collect()
}

/// PointCloud2 with float32 x/y/z padded to 16 bytes (what depth drivers publish).
fn padded_cloud2(header: &Header, points: &[Point3<f64>]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(16 * points.len() + 128);
    let sec = header.stamp_ns / 1_000_000_000;
    w.i32(sec as i32);
    w.u32((header.stamp_ns % 1_000_000_000) as u32);
    w.string(&header.frame_id);
    w.u32(1);
    w.u32(points.len() as u32);
    w.sequence_len(3);
    for (i, name) in ["x", "y", "z"].iter().enumerate() {
        w.string(name);
        w.u32(4 * i as u32);
        w.u8(7);
        w.u32(1);
    }
    w.bool(false);
    w.u32(16);
    w.u32(16 * points.len() as u32);
    let mut data = Vec::with_capacity(16 * points.len());
    for p in points {
        for v in [p.x, p.y, p.z, 0.0] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    w.bytes(&data);
    w.bool(true);
    w.into_bytes()
}

/// Median and p99 (ms) of `REPS` runs after two warm-ups.
fn time_ms(mut f: impl FnMut()) -> (f64, f64) {
    f();
    f();
    let mut t: Vec<f64> = (0..REPS)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[REPS / 2], t[(REPS * 99 / 100).min(REPS - 1)])
}

fn main() {
    let points = surface();
    let header = Header {
        stamp_ns: 1_766_000_000_000_000_000,
        frame_id: "camera_link".into(),
    };
    let cloud = PointCloud::new("camera_link", points.clone()).with_stamp_ns(header.stamp_ns);
    let native = cloud_to_foxglove(&cloud).encode_to_vec();
    let ros12 = encode_point_cloud2(&header, &points);
    let ros16 = padded_cloud2(&header, &points);
    let mb = |bytes: usize, ms: f64| bytes as f64 / 1e6 / (ms / 1e3);
    println!("{POINTS} points, {REPS} runs; median / p99 ms; throughput at the median");

    let (m, p) = time_ms(|| {
        let _ = encode_point_cloud2(&header, &points);
    });
    println!(
        "PointCloud2 encode (12 B/pt)      {m:7.3} / {p:7.3} ms  {:7.0} MB/s",
        mb(ros12.len(), m)
    );
    let (ros_m, ros_p) = time_ms(|| {
        let _ = decode_point_cloud2(&ros16).expect("decodes");
    });
    println!(
        "PointCloud2 decode (16 B/pt)      {ros_m:7.3} / {ros_p:7.3} ms  {:7.0} MB/s",
        mb(ros16.len(), ros_m)
    );
    let (m12, p12) = time_ms(|| {
        let _ = decode_point_cloud2(&ros12).expect("decodes");
    });
    println!(
        "PointCloud2 decode (12 B/pt)      {m12:7.3} / {p12:7.3} ms  {:7.0} MB/s",
        mb(ros12.len(), m12)
    );
    let (nat_m, nat_p) = time_ms(|| {
        let m = foxglove::messages::PointCloud::decode(native.as_slice()).expect("decodes");
        let _ = cloud_from_foxglove(&m).expect("converts");
    });
    println!(
        "foxglove.PointCloud decode        {nat_m:7.3} / {nat_p:7.3} ms  {:7.0} MB/s",
        mb(native.len(), nat_m)
    );

    let pose = Isometry3::translation(0.1, 0.2, 1.0);
    let cov = Matrix6::identity() * 1e-4;
    let (re, _) = time_ms(|| {
        for _ in 0..1000 {
            let _ = PoseWithCovarianceStamped {
                header: header.clone(),
                pose,
                covariance: cov,
            }
            .encode();
        }
    });
    let (ne, _) = time_ms(|| {
        for _ in 0..1000 {
            let _ = estimate_to_wire(&EstimateFields {
                stamp_ns: header.stamp_ns,
                frame_id: "grasp_valve",
                mode: TaskMode::GraspValve,
                target_from_sensor: pose,
                covariance: cov,
                method: "ransac+icp",
                latency_ns: 0,
                error: None,
            })
            .encode_to_vec();
        }
    });
    println!(
        "PoseWithCovarianceStamped encode  {:7.4} ms each; spirit.v1.Estimate {:7.4} ms",
        re / 1e3,
        ne / 1e3
    );
    println!(
        "ROS path added per cloud → estimate (16 B/pt cloud): median {:+.3} ms, p99 {:+.3} ms",
        ros_m - nat_m + (re - ne) / 1e3,
        ros_p - nat_p + (re - ne) / 1e3
    );
}
