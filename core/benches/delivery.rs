//! zenoh delivery on loopback (issue #3): 100k-point `foxglove.PointCloud`s at 30 Hz from one
//! session to another, counted at the receiver, while a 1 kHz loop in the receiving process
//! measures its wake-up lateness. `cargo bench -p spirit-core --bench delivery [-- SECONDS]`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use nalgebra::Point3;
use spirit_core::cloud::PointCloud;
use spirit_core::msg::Topic;
use spirit_core::msg::cloud::cloud_to_foxglove;
use spirit_core::net::{NetArgs, Node};
use spirit_core::runtime::{free_loopback_port, lateness_probe};

fn main() {
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(10.0);
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let sender = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "bench",
        "sensor",
    )
    .expect("sender");
    let receiver = Node::open(
        &NetArgs::loopback(None, Some(endpoint)),
        "bench",
        "perceive",
    )
    .expect("receiver");
    let received = Arc::new(AtomicU64::new(0));
    let bytes = Arc::new(AtomicU64::new(0));
    let (r, b) = (Arc::clone(&received), Arc::clone(&bytes));
    let _sub = receiver
        .raw_subscriber(move |s| {
            if s.key.ends_with("sensor/points") {
                r.fetch_add(1, Ordering::Relaxed);
                b.fetch_add(s.payload.len() as u64, Ordering::Relaxed);
            }
        })
        .expect("subscribe");
    let publisher = sender
        .publisher::<foxglove::messages::PointCloud>(Topic::SensorPoints)
        .expect("publisher");
    std::thread::sleep(Duration::from_millis(500));

    // Eight distinct 100k-point frames, encoded once; each send is a fresh message.
    let frames: Vec<_> = (0..8)
        .map(|f| {
            let points = (0..100_000)
                .map(|i| {
                    Point3::new(
                        f64::from(i % 320) * 0.01,
                        f64::from(i / 320) * 0.01,
                        1.0 + f64::from(f) * 1e-3,
                    )
                })
                .collect();
            cloud_to_foxglove(&PointCloud::new("sensor", points))
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let ticker = lateness_probe(
        Arc::clone(&stop),
        false,
        spirit_core::runtime::LoopWake::Sleep,
    )
    .expect("probe");
    let n = (seconds * 30.0) as u64;
    let t0 = Instant::now();
    for k in 0..n {
        let due = t0 + Duration::from_secs_f64(k as f64 / 30.0);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        publisher.put(&frames[(k % 8) as usize]).expect("put");
    }
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::Relaxed);
    let lateness = ticker.join().expect("ticker").quantiles();
    let got = received.load(Ordering::Relaxed);
    println!(
        "delivery: {n} clouds of 100k points at 30 Hz over {seconds} s: received {got}, lost {} ({:.1} MB/s); 1 kHz loop lateness p50 {:.0} µs p99 {:.0} µs max {:.0} µs (normal priority)",
        n.saturating_sub(got),
        bytes.load(Ordering::Relaxed) as f64 / seconds / 1e6,
        lateness.p50,
        lateness.p99,
        lateness.max
    );
}
