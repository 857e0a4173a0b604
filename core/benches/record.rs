//! Recorder throughput (issue #3: ≥ 100 MB/s sustained): `cargo bench -p spirit-core --bench record`.
//! Writes 100k-point `foxglove.PointCloud`s (1.2 MB each) to a file in the system temp directory.

use std::time::Instant;

use foxglove::Encode as _;
use nalgebra::Point3;
use prost::Message;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use spirit_core::cloud::PointCloud;
use spirit_core::msg::cloud::cloud_to_foxglove;
use spirit_core::record::{Recorder, RecorderOptions};

/// Eight distinct twin-like frames: a surface with per-frame depth noise (identical frames would
/// compress to nothing and flatter zstd).
fn frames() -> Vec<Vec<u8>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.002).expect("valid");
    (0..8)
        .map(|_| {
            let points: Vec<Point3<f64>> = (0..100_000)
                .map(|i| {
                    let u = f64::from(i % 320) / 320.0;
                    let v = f64::from(i / 320) / 312.0;
                    Point3::new(
                        u * 2.0 - 1.0,
                        v * 1.5,
                        1.5 + 0.1 * (6.0 * u).sin() + noise.sample(&mut rng),
                    )
                })
                .collect();
            cloud_to_foxglove(&PointCloud::new("sensor", points)).encode_to_vec()
        })
        .collect()
}

fn main() {
    let path =
        std::env::temp_dir().join(format!("spirit-record-bench-{}.mcap", std::process::id()));
    let frames = frames();
    let count = 200usize;
    for compress in [true, false] {
        let file = std::io::BufWriter::new(std::fs::File::create(&path).expect("temp file"));
        let mut rec = Recorder::new(
            file,
            RecorderOptions {
                compress,
                ..RecorderOptions::default()
            },
        )
        .expect("header");
        let schema = foxglove::messages::PointCloud::get_schema().expect("schema");
        let ch = rec
            .channel("spirit/r1/sensor/points", &schema.name, &schema.data)
            .expect("channel");
        let t = Instant::now();
        for k in 0..count {
            let stamp = k as i64 * 33_333_333;
            rec.write(ch, stamp, stamp, &frames[k % frames.len()])
                .expect("write");
        }
        rec.finish().expect("finish");
        let secs = t.elapsed().as_secs_f64();
        let mb = frames.iter().map(Vec::len).sum::<usize>() as f64 / frames.len() as f64
            * count as f64
            / 1e6;
        let on_disk = std::fs::metadata(&path).map_or(0, |m| m.len()) as f64 / 1e6;
        println!(
            "record {count} distinct-noise 100k-point clouds, zstd {}: {:.0} MB/s ({mb:.0} MB in {secs:.2} s, {on_disk:.0} MB on disk)",
            if compress { "on" } else { "off" },
            mb / secs
        );
    }
    std::fs::remove_file(&path).ok();
}
