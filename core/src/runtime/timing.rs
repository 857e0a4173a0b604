//! The loops' timing: a [`LoopClock`] per 1 kHz loop (SCHED_FIFO where granted,
//! [`realtime_priority`]; else the unprivileged [`LoopWake`] requests), sleeping to a deadline and
//! measuring the lateness; a fixed-size [`Histogram`] of microseconds; the benchmarks'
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
    lateness_us(deadline)
}

fn lateness_us(deadline: Instant) -> f64 {
    Instant::now()
        .saturating_duration_since(deadline)
        .as_secs_f64()
        * 1e6
}

/// The slice a 1 kHz loop asks the fair scheduler for (ns): the least the kernel accepts.
const SHORT_SLICE_NS: u64 = 100_000;

/// How long before its deadline a [`LoopWake::Spin`] loop stops sleeping and spins (µs).
pub const SPIN_US: u64 = 200;

/// How a 1 kHz loop at normal priority waits for its tick (`--loop-wake`). SCHED_FIFO, where
/// asked for and granted, comes before all of these (BENCHMARKS.md, issue #19, measures each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum LoopWake {
    /// A 0.1 ms EEVDF slice (Linux ≥ 6.12, no privileges) and 1 ns timer slack, then a plain
    /// sleep: a waking loop preempts a worker instead of waiting out its slice.
    #[default]
    Slice,
    /// A plain sleep with the kernel's default slice and timer slack.
    Sleep,
    /// As `Slice`, but sleeps only until [`SPIN_US`] before the deadline and spins the rest:
    /// about a fifth of a core per loop.
    Spin,
}

/// How one loop thread actually keeps time: what [`loop_clock`] was granted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopClock {
    fifo: bool,
    wake: LoopWake,
    slice_granted: bool,
}

impl LoopClock {
    /// Sleeps (and with [`LoopWake::Spin`] spins) until `deadline`; returns how late it woke
    /// (µs).
    pub fn sleep_until(&self, deadline: Instant) -> f64 {
        if self.fifo || self.wake != LoopWake::Spin {
            return sleep_until(deadline);
        }
        let early = deadline.checked_sub(Duration::from_micros(SPIN_US));
        if let Some(early) = early {
            let now = Instant::now();
            if early > now {
                thread::sleep(early - now);
            }
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        lateness_us(deadline)
    }

    /// What ran, for the run's figures: `sched_fifo`, `short_slice`, `short_slice+spin`,
    /// `sleep`, or `sleep (short slice refused)` / `spin (short slice refused)` on a kernel
    /// without it.
    pub fn describe(&self) -> &'static str {
        match (self.fifo, self.wake, self.slice_granted) {
            (true, _, _) => "sched_fifo",
            (false, LoopWake::Sleep, _) => "sleep",
            (false, LoopWake::Slice, true) => "short_slice",
            (false, LoopWake::Slice, false) => "sleep (short slice refused)",
            (false, LoopWake::Spin, true) => "short_slice+spin",
            (false, LoopWake::Spin, false) => "spin (short slice refused)",
        }
    }
}

/// Prepares the calling loop thread: SCHED_FIFO when `fifo` asks for it and it is granted,
/// else `wake`'s unprivileged requests. Refusals are logged once and never fatal.
pub fn loop_clock(loop_name: &str, fifo: bool, wake: LoopWake) -> LoopClock {
    if fifo && realtime_priority(loop_name) {
        return LoopClock {
            fifo: true,
            wake,
            slice_granted: false,
        };
    }
    let slice_granted = match wake {
        LoopWake::Sleep => false,
        LoopWake::Slice | LoopWake::Spin => {
            if let Err(e) = super::sched::tight_timer_slack() {
                tracing::warn!(loop_name, error = %e, "timer slack not tightened");
            }
            match super::sched::request_short_slice(SHORT_SLICE_NS) {
                Ok(granted) if granted == SHORT_SLICE_NS => true,
                Ok(granted) => {
                    tracing::info!(
                        loop_name,
                        granted,
                        "the kernel keeps its own slice (Linux < 6.12?): plain sleep"
                    );
                    false
                }
                Err(e) => {
                    tracing::warn!(loop_name, error = %e, "short scheduler slice refused");
                    false
                }
            }
        }
    };
    LoopClock {
        fifo: false,
        wake,
        slice_granted,
    }
}

/// A 1 kHz loop that only measures its own wake-up lateness (µs) until `stop`, kept as
/// [`loop_clock`] grants for `fifo` and `wake`: the benchmarks' probe of whether other work
/// disturbs a control loop.
pub fn lateness_probe(
    stop: Arc<AtomicBool>,
    fifo: bool,
    wake: LoopWake,
) -> std::io::Result<thread::JoinHandle<Histogram>> {
    thread::Builder::new()
        .name("loop-1khz".into())
        .spawn(move || {
            let clock = loop_clock("lateness probe", fifo, wake);
            let mut h = Histogram::default();
            let t0 = Instant::now();
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                k += 1;
                h.add(clock.sleep_until(t0 + Duration::from_millis(k)));
            }
            h
        })
}

/// Asks for real-time (SCHED_FIFO) scheduling of the calling 1 kHz loop thread; true when
/// granted. Needs CAP_SYS_NICE or root; without it the loop runs at normal priority and this is
/// logged once.
pub fn realtime_priority(loop_name: &str) -> bool {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let priority = ThreadPriority::Crossplatform(80u8.try_into().unwrap_or_default());
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    match set_thread_priority_and_policy(thread_native_id(), priority, policy) {
        Ok(()) => true,
        Err(e) => {
            tracing::warn!(
                loop_name,
                error = ?e,
                "no real-time priority for the control loop; jitter will be higher"
            );
            false
        }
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
