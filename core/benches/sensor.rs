//! The simulated depth sensor's ray casting (issue #14: in the embedded demo a 160×120 capture
//! took ~55 ms, half the estimate's age): `cargo bench -p spirit-core --bench sensor`.
//!
//! One thread (the demo's sensor has a worker of its own). Three scenes, so the figure does not
//! fit the mock-up alone:
//! - `mockup`: the twin (long pipe facets, a finely tessellated handwheel), 160×120 frames from
//!   each mode's key view, eight eyes on a ring around it, and a wide view;
//! - `plant`: 120 pipes of random length and direction, elbows (tori) and boxes in a 10 m hall —
//!   ~100k triangles, many long and thin, crossing each other;
//! - `soup`: 20k small random triangles in a 4 m cube (a scanned-mesh-like density).
//!
//! And the start-up cost the console and the demo both pay: the four partitions' reference
//! clouds (9 noise-free 320×240 renders each).

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spirit_core::twin::{Bvh, DepthCamera, DigitalTwin, TaskMode, TriangleMesh, look_at};

const REPS: usize = 3;

/// Median ms per frame and µs per ray of `frames` captures from `views`.
fn time_frames(bvh: &Bvh, camera: &DepthCamera, views: &[Isometry3<f64>]) -> (f64, f64, usize) {
    let rays = f64::from(camera.intrinsics.width * camera.intrinsics.height);
    let mut per_frame = Vec::new();
    let mut points = 0;
    for rep in 0..REPS {
        for (i, v) in views.iter().enumerate() {
            let t = Instant::now();
            let cloud = camera
                .capture(bvh, v, (rep * views.len() + i) as u64)
                .expect("capture");
            per_frame.push(t.elapsed().as_secs_f64() * 1e3);
            points += cloud.len();
        }
    }
    per_frame.sort_by(f64::total_cmp);
    let median = per_frame[per_frame.len() / 2];
    (median, median * 1e3 / rays, points / per_frame.len().max(1))
}

fn soup(rng: &mut ChaCha8Rng) -> TriangleMesh {
    let mut v = Vec::new();
    let mut t = Vec::new();
    for i in 0..20_000u32 {
        let c = Point3::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(0.0..4.0),
        );
        for _ in 0..3 {
            v.push(
                c + Vector3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                ),
            );
        }
        t.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    TriangleMesh::new("soup", v, t).expect("soup")
}

/// Views from a ring of eyes around `centre` at `radius`, looking at it.
fn ring_views(centre: Point3<f64>, radius: f64, height: f64, n: usize) -> Vec<Isometry3<f64>> {
    (0..n)
        .filter_map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            let eye = centre + Vector3::new(radius * a.cos(), radius * a.sin(), height);
            look_at(&eye, &centre)
        })
        .collect()
}

fn main() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let camera = DepthCamera::default();
    pool.install(|| {
        let twin = DigitalTwin::mockup().expect("twin");
        let t = Instant::now();
        let bvh = twin.bvh().expect("bvh");
        let build_ms = t.elapsed().as_secs_f64() * 1e3;
        // Each mode's key view and eight eyes on a 0.3 m ring around it (as the partitions are
        // rendered), and a wide view of the whole mock-up from 4 m.
        let mut views: Vec<Isometry3<f64>> = Vec::new();
        for m in TaskMode::ALL {
            let p = twin.partition(m);
            views.extend(look_at(&p.key_eye, &p.key_target));
            for k in 0..8 {
                let a = std::f64::consts::TAU * f64::from(k) / 8.0;
                let eye = p.key_eye + Vector3::new(0.3 * a.cos(), 0.0, 0.3 * a.sin());
                views.extend(look_at(&eye, &p.key_target));
            }
        }
        views.extend(look_at(&Point3::new(0.0, -4.0, 2.5), &Point3::new(0.0, 0.0, 0.8)));
        let (ms, us, pts) = time_frames(&bvh, &camera, &views);
        println!(
            "mockup: {} triangles (build {build_ms:.1} ms), 160×120 frame {ms:.2} ms, {us:.3} µs/ray, {pts} points/frame ({} views)",
            bvh.len(),
            views.len()
        );
        let t = Instant::now();
        for m in TaskMode::ALL {
            twin.partition_cloud(m, &bvh).expect("partition");
        }
        println!(
            "mockup: the four partitions' reference clouds (36 renders at 320×240) {:.2} s",
            t.elapsed().as_secs_f64()
        );

        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (name, mesh, views) in [
            (
                "plant",
                spirit_core::twin::generated::plant(&mut rng, 120).expect("plant"),
                ring_views(Point3::new(0.0, 0.0, 1.0), 2.5, 0.8, 24),
            ),
            (
                "soup",
                soup(&mut rng),
                ring_views(Point3::new(0.0, 0.0, 2.0), 3.5, 0.5, 24),
            ),
        ] {
            let t = Instant::now();
            let bvh = Bvh::build(&mesh);
            let build_ms = t.elapsed().as_secs_f64() * 1e3;
            let far = DepthCamera {
                max_depth_m: 8.0,
                ..camera
            };
            let (ms, us, pts) = time_frames(&bvh, &far, &views);
            println!(
                "{name}: {} triangles (build {build_ms:.1} ms), 160×120 frame {ms:.2} ms, {us:.3} µs/ray, {pts} points/frame",
                bvh.len()
            );
        }
    });
}
