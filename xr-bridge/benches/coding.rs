//! Cloud codings on the demo's own clouds (issue #18 figures): bytes per point and encode /
//! decode time of coding 1 (box16) and coding 2 (grid-delta-deflate), with and without colour,
//! whole and decimated (stride and view-dependent).
//!
//! `cargo bench -p spirit-xr-bridge --bench coding -- [--frames N]`
//!
//! Clouds: the demo's depth camera (160 × 120, Kinect-like noise) and a denser one (320 × 240,
//! the same noise: ≈ 50k points) ray-casting the mock-up twin from each task mode's key view and
//! from views jittered around it (seeded), in the sensor's scan order as the demo publishes
//! them. The demo's clouds carry no colour, so colour is made as an RGB-D camera on this twin
//! would see it: a Lambertian shade of the true surface normal with per-channel sensor noise
//! (σ = 3 of 255), and — the worst case, incompressible — uniformly random RGB565. A random
//! unordered patch (the fan-out benchmark's synthetic cloud) shows what losing scan order costs.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use spirit_core::sim::key_views;
use spirit_core::twin::{DepthCamera, DigitalTwin, PinholeIntrinsics};
use spirit_xr_bridge::protocol::{GridCloud, QuantisedCloud, encode_cloud, encode_compact_cloud};
use spirit_xr_bridge::synthetic;
use spirit_xr_bridge::view_decimation::{self, HeadView};

fn arg(name: &str) -> Option<usize> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

/// One captured frame: points in the sensor frame (scan order) and the shade of each.
struct Frame {
    points: Vec<Point3<f32>>,
    shade: Vec<f32>,
    world_from_sensor: Isometry3<f64>,
}

fn frames(camera: &DepthCamera, per_view: usize) -> Vec<Frame> {
    let twin = DigitalTwin::mockup().expect("twin");
    let bvh = twin.bvh().expect("bvh");
    let views = key_views(&twin).expect("key views");
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let mut out = Vec::new();
    for (v, view) in views.iter().enumerate() {
        for k in 0..per_view {
            // Jitter: ±5 cm and ±4° around the key view (the first frame is the key view).
            let jitter = if k == 0 {
                Isometry3::identity()
            } else {
                Isometry3::from_parts(
                    Translation3::new(
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                    ),
                    UnitQuaternion::from_euler_angles(
                        rng.random_range(-0.07..0.07),
                        rng.random_range(-0.07..0.07),
                        rng.random_range(-0.07..0.07),
                    ),
                )
            };
            let world_from_sensor = view * jitter;
            let cloud = camera
                .capture_with_normals(&bvh, &world_from_sensor, (v * 100 + k) as u64)
                .expect("capture");
            let normals = cloud.normals().expect("normals");
            let points: Vec<Point3<f32>> = cloud.points().iter().map(|p| p.cast()).collect();
            let shade = cloud
                .points()
                .iter()
                .zip(normals)
                .map(|(p, n)| {
                    let towards_sensor = -p.coords.normalize();
                    (0.25 + 0.75 * n.dot(&towards_sensor).max(0.0)) as f32
                })
                .collect();
            out.push(Frame {
                points,
                shade,
                world_from_sensor,
            });
        }
    }
    out
}

#[derive(Clone, Copy, PartialEq)]
enum Colour {
    None,
    Shaded,
    Random,
}

fn colours(frame: &Frame, colour: Colour, seed: u64) -> Option<Vec<[u8; 3]>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0_f32, 3.0).expect("normal");
    match colour {
        Colour::None => None,
        Colour::Shaded => Some(
            frame
                .shade
                .iter()
                .map(|s| {
                    // A grey-blue painted steel, lit from the sensor.
                    [178.0, 186.0, 204.0].map(|base: f32| {
                        (base * s + noise.sample(&mut rng))
                            .round()
                            .clamp(0.0, 255.0) as u8
                    })
                })
                .collect(),
        ),
        Colour::Random => Some((0..frame.points.len()).map(|_| rng.random()).collect()),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// A head 1.5 m behind the sensor and 0.3 m above it, looking where the sensor looks, turned
/// 30° to one side: about half of the cloud is in its view.
fn head_for(world_from_sensor: &Isometry3<f64>) -> Isometry3<f64> {
    // Sensor optical frame (x right, y down, z forward) → WebXR viewer (x right, y up, −z
    // forward): a half turn about x.
    let viewer_from_optical =
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians());
    world_from_sensor
        * Isometry3::from_parts(
            Translation3::new(0.0, -0.3, -1.5),
            viewer_from_optical.inverse() * turn,
        )
}

struct Row {
    name: String,
    points: f64,
    box16: f64,
    grid: f64,
    grid_half_stride: f64,
    grid_half_view: f64,
    encode_ms: f64,
    decode_ms: f64,
}

fn measure(name: &str, frames: &[Frame], colour: Colour) -> Row {
    let (mut pts, mut b16, mut g, mut gs, mut gv) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut enc, mut dec) = (Vec::new(), Vec::new());
    for (f, frame) in frames.iter().enumerate() {
        let rgb = colours(frame, colour, f as u64);
        let q = QuantisedCloud::quantise(&frame.points, rgb.as_deref());
        let n = q.len();
        let box16 = encode_cloud(1, 0, 0, &frame.world_from_sensor, n as u32, &q, usize::MAX);
        let started = Instant::now();
        let grid = GridCloud::from_quantised(&q);
        let all: Vec<usize> = (0..n).collect();
        let whole = encode_compact_cloud(1, 0, 0, &frame.world_from_sensor, n as u32, &grid, &all);
        enc.push(started.elapsed().as_secs_f64() * 1e3);
        let started = Instant::now();
        let back = spirit_xr_bridge::protocol::decode_server(&whole).expect("decodes");
        dec.push(started.elapsed().as_secs_f64() * 1e3);
        drop(back);
        let half = n / 2;
        let stride: Vec<usize> = q.decimated_indices(half).collect();
        let by_stride =
            encode_compact_cloud(1, 0, 0, &frame.world_from_sensor, n as u32, &grid, &stride);
        let head = HeadView::new(
            &head_for(&frame.world_from_sensor),
            &frame.world_from_sensor,
        );
        let chosen = view_decimation::choose(&grid, half, &head);
        let by_view =
            encode_compact_cloud(1, 0, 0, &frame.world_from_sensor, n as u32, &grid, &chosen);
        pts += n as f64;
        b16 += (box16.len() - 80) as f64;
        g += (whole.len() - 64) as f64;
        gs += (by_stride.len() - 64) as f64 * n as f64 / stride.len().max(1) as f64;
        gv += (by_view.len() - 64) as f64 * n as f64 / chosen.len().max(1) as f64;
    }
    Row {
        name: name.to_string(),
        points: pts / frames.len() as f64,
        box16: b16 / pts,
        grid: g / pts,
        grid_half_stride: gs / pts,
        grid_half_view: gv / pts,
        encode_ms: median(enc),
        decode_ms: median(dec),
    }
}

/// Raw DEFLATE of `input` at `level` with `strategy` (miniz's): (bytes, µs).
fn deflate(input: &[u8], level: i32, strategy: i32) -> (usize, f64) {
    use miniz_oxide::deflate::core::{
        CompressorOxide, TDEFLFlush, TDEFLStatus, compress, create_comp_flags_from_zip_params,
    };
    let started = Instant::now();
    let mut c = CompressorOxide::new(create_comp_flags_from_zip_params(level, 0, strategy));
    let mut out = vec![0_u8; input.len() + 1024];
    let (status, _, n) = compress(&mut c, input, &mut out, TDEFLFlush::Finish);
    assert_eq!(status, TDEFLStatus::Done);
    (n, started.elapsed().as_secs_f64() * 1e6)
}

/// Order-0 entropy of `bytes` (bits per byte).
fn entropy(bytes: &[u8]) -> f64 {
    let mut counts = [0usize; 256];
    for &b in bytes {
        counts[usize::from(b)] += 1;
    }
    let n = bytes.len().max(1) as f64;
    counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / n;
            -p * p.log2()
        })
        .sum()
}

/// Per plane of one frame: bits per point raw (varint bytes), order-0 entropy, and deflated
/// at levels 1, 6 and 9 (each plane alone).
fn planes_report(frame: &Frame) {
    let rgb = colours(frame, Colour::Shaded, 0);
    let q = QuantisedCloud::quantise(&frame.points, rgb.as_deref());
    let grid = GridCloud::from_quantised(&q);
    let n = grid.len();
    let all: Vec<usize> = (0..n).collect();
    let along_rays = grid.pack(&all).along_rays;
    let (planes, ends) = grid.planes(&all, along_rays);
    let mut parts = Vec::new();
    let mut start = 0;
    for &end in &ends {
        parts.push(&planes[start..end]);
        start = end;
    }
    println!("  predicted along rays: {along_rays}");
    for (name, p) in ["z", "x", "y", "red", "green", "blue"].iter().zip(parts) {
        let bits = |level, strategy| {
            let (b, us) = deflate(p, level, strategy);
            format!("{:.2} ({us:.0} µs)", b as f64 * 8.0 / n as f64)
        };
        println!(
            "  {name}: raw {:.2} bit/pt, H0 {:.2} bit/byte, deflate L1 {} L6 {} huffman-only {} RLE {} bit/pt",
            p.len() as f64 * 8.0 / n as f64,
            entropy(p),
            bits(1, 0),
            bits(6, 0),
            bits(1, 2),
            bits(1, 3)
        );
    }
    let whole =
        |level| miniz_oxide::deflate::compress_to_vec(&planes, level).len() as f64 / n as f64;
    println!(
        "  all planes together: L1 {:.2} L6 {:.2} L9 {:.2} B/pt ({n} points)",
        whole(1),
        whole(6),
        whole(9)
    );
}

fn main() {
    let per_view = arg("--frames").unwrap_or(10);
    if let Some(path) = std::env::args().skip_while(|a| a != "--dump").nth(1) {
        // One compact message of the synthetic 50k patch, for timing the page's decoder alone.
        let points = synthetic::cloud_points(50_000, 0, 3);
        let q = QuantisedCloud::quantise(&points, None);
        let grid = GridCloud::from_quantised(&q);
        let all: Vec<usize> = (0..grid.len()).collect();
        let m = encode_compact_cloud(1, 0, 0, &Isometry3::identity(), 50_000, &grid, &all);
        std::fs::write(&path, m).expect("dump");
        return;
    }
    if std::env::args().any(|a| a == "--planes") {
        let dense = DepthCamera {
            intrinsics: PinholeIntrinsics::from_fov(320, 240, 60f64.to_radians()),
            ..DepthCamera::default()
        };
        for f in frames(&DepthCamera::default(), 1)
            .iter()
            .chain(frames(&dense, 1).iter().take(1))
        {
            planes_report(f);
        }
        return;
    }
    let demo = DepthCamera::default();
    let dense = DepthCamera {
        intrinsics: PinholeIntrinsics::from_fov(320, 240, 60f64.to_radians()),
        ..demo
    };
    println!("cloud codings, {per_view} frames per key view, 4 key views");
    println!(
        "| clouds | points | box16 B/pt | grid-delta B/pt, whole | ½ by stride | ½ by view | encode ms p50 (whole) | decode ms p50 (whole) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (camera_name, camera) in [
        ("demo camera 160×120", demo),
        ("dense camera 320×240", dense),
    ] {
        let captured = frames(&camera, per_view);
        for (colour_name, colour) in [
            ("no colour", Colour::None),
            ("shaded colour + noise", Colour::Shaded),
            ("random colour", Colour::Random),
        ] {
            rows.push(measure(
                &format!("{camera_name}, {colour_name}"),
                &captured,
                colour,
            ));
        }
    }
    // The fan-out benchmark's synthetic patch (50k points, smooth colour) in its scan order,
    // and shuffled: what a cloud that lost its scan order costs.
    let patch = |shuffled: bool| -> Vec<Frame> {
        (0..4)
            .map(|seed| {
                let mut points = synthetic::cloud_points(50_000, 0, seed);
                if shuffled {
                    use rand::seq::SliceRandom;
                    points.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
                }
                Frame {
                    shade: vec![1.0; points.len()],
                    points,
                    world_from_sensor: Isometry3::identity(),
                }
            })
            .collect()
    };
    rows.push(measure(
        "synthetic patch 50k (fan-out bench), scan order, shaded",
        &patch(false),
        Colour::Shaded,
    ));
    rows.push(measure(
        "the same patch shuffled (no scan order), shaded",
        &patch(true),
        Colour::Shaded,
    ));
    for r in &rows {
        println!(
            "| {} | {:.0} | {:.2} | **{:.2}** | {:.2} | {:.2} | {:.2} | {:.2} |",
            r.name,
            r.points,
            r.box16,
            r.grid,
            r.grid_half_stride,
            r.grid_half_view,
            r.encode_ms,
            r.decode_ms
        );
    }
}
