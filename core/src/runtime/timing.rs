//! The loops' timing: [`sleep_until`] a deadline measuring the lateness, SCHED_FIFO
//! ([`realtime_priority`]), a fixed-size [`Histogram`] of microseconds, and the benchmarks'
//! [`lateness_probe`].

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use crate::eval::Quantiles;

/// Sleeps until `deadline` and returns how late it woke (µs).
pub(crate) fn sleep_until(deadline: Instant) -> f64 {
    let now = Instant::now();
    if deadline > now {
        thread::sleep(deadline - now);
    }
    Instant::now()
        .saturating_duration_since(deadline)
        .as_secs_f64()
        * 1e6
}

/// A 1 kHz loop that only measures its own wake-up lateness (µs) until `stop`, at normal
/// priority or (`fifo`) with SCHED_FIFO as the demo's loops ask for: the benchmarks' probe of
/// whether other work disturbs a control loop.
pub fn lateness_probe(
    stop: Arc<AtomicBool>,
    fifo: bool,
) -> std::io::Result<thread::JoinHandle<Histogram>> {
    thread::Builder::new()
        .name("loop-1khz".into())
        .spawn(move || {
            if fifo {
                realtime_priority("lateness probe");
            }
            let mut h = Histogram::default();
            let t0 = Instant::now();
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                k += 1;
                h.add(sleep_until(t0 + Duration::from_millis(k)));
            }
            h
        })
}

/// Asks for real-time (SCHED_FIFO) scheduling of the calling 1 kHz loop thread. Needs
/// CAP_SYS_NICE or root; without it the loop runs at normal priority and this is logged once.
pub fn realtime_priority(loop_name: &str) {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let priority = ThreadPriority::Crossplatform(80u8.try_into().unwrap_or_default());
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    if let Err(e) = set_thread_priority_and_policy(thread_native_id(), priority, policy) {
        tracing::warn!(
            loop_name,
            error = ?e,
            "no real-time priority for the control loop; jitter will be higher"
        );
    }
}

/// A fixed-size histogram of microseconds (1 µs bins up to 50 ms, one overflow bin): quantiles
/// of a 10-minute run without a growing buffer.
pub struct Histogram {
    bins: Vec<u64>,
    max: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            bins: vec![0; 50_001],
            max: 0.0,
        }
    }
}

impl Histogram {
    /// Adds one value (µs).
    pub fn add(&mut self, us: f64) {
        let us = us.max(0.0);
        self.max = self.max.max(us);
        let i = (us as usize).min(self.bins.len() - 1);
        self.bins[i] += 1;
    }

    /// Adds every value of `other`.
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            *a += b;
        }
        self.max = self.max.max(other.max);
    }

    /// p50, p99 (to the µs bin) and the exact maximum.
    pub fn quantiles(&self) -> Quantiles {
        let n: u64 = self.bins.iter().sum();
        let at = |f: f64| {
            if n == 0 {
                return f64::NAN;
            }
            let target = ((n - 1) as f64 * f).round() as u64;
            let mut seen = 0;
            for (i, c) in self.bins.iter().enumerate() {
                seen += c;
                if seen > target {
                    return i as f64;
                }
            }
            self.max
        };
        Quantiles {
            p50: at(0.5),
            p99: at(0.99),
            max: self.max,
        }
    }
}
