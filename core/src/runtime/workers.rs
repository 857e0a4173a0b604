//! The worker pools of the sensor's ray casting and of perception, made one way for every runner
//! (the demo's threads, the separate `spirit sim` and `spirit perceive` processes).
//!
//! Each gets workers of its own: on a shared one every cloud waited for the previous estimate
//! and every estimate for the next ray cast (≈ 40 % of that worker's time; BENCHMARKS.md, issue
//! #14). Not rayon's default pool, so the 1 kHz loops keep a core on a 2-core machine (with the
//! default pool their p99 lateness was 3 ms).

use rayon::{ThreadPool, ThreadPoolBuildError, ThreadPoolBuilder};

/// The simulated sensor's ray-casting pool: one worker, threads named `sensor-<i>`.
pub fn sensor_workers() -> Result<ThreadPool, ThreadPoolBuildError> {
    ThreadPoolBuilder::new()
        .num_threads(1)
        .thread_name(|i| format!("sensor-{i}"))
        .build()
}

/// Perception's pool: `threads` workers (at least one), threads named `perception-<i>`.
pub fn perception_workers(threads: usize) -> Result<ThreadPool, ThreadPoolBuildError> {
    ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("perception-{i}"))
        .build()
}
