//! [`LinkHealth`]: per-topic message rates, latencies and decode errors, and which nodes are
//! alive — the console's view of the zenoh link.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Counters of one topic.
#[derive(Debug, Clone, Default)]
pub struct TopicHealth {
    /// Messages accepted.
    pub received: u64,
    /// Messages refused, by cause (sorted for a stable display).
    pub rejected: BTreeMap<String, u64>,
    /// Receive times of the last second (ns), for the rate.
    recent_ns: VecDeque<i64>,
    /// Latest message stamp → receive time (ms); None when the message had no usable stamp.
    pub last_latency_ms: Option<f64>,
    /// Largest latency seen in the last second (ms).
    pub max_latency_ms: f64,
    /// Latencies of the last second that are larger than every later one, oldest first (a
    /// monotonic queue: the front is the window's maximum, each message costs O(1) amortised —
    /// five topics arrive at 1 kHz and rescanning a second of them per message was a tenth of
    /// the console's CPU).
    latencies: VecDeque<(i64, f64)>,
    /// Receive time of the latest message (ns).
    pub last_received_ns: Option<i64>,
}

impl TopicHealth {
    /// Messages per second over the last second before `now_ns`.
    pub fn rate_hz(&self, now_ns: i64) -> f64 {
        self.recent_ns
            .iter()
            .filter(|&&t| t > now_ns - 1_000_000_000)
            .count() as f64
    }

    /// Total refused.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
}

/// The link as the console sees it.
#[derive(Debug, Clone, Default)]
pub struct LinkHealth {
    /// Per topic suffix (`robot/state`, …), sorted.
    pub topics: BTreeMap<String, TopicHealth>,
    /// Nodes whose liveliness token is up.
    pub alive: BTreeSet<String>,
    /// Nodes seen alive once and now gone.
    pub lost: BTreeSet<String>,
}

impl LinkHealth {
    /// Counts an accepted message on `topic`, received at `received_ns`, stamped `stamp_ns`.
    pub fn accept(&mut self, topic: &str, received_ns: i64, stamp_ns: Option<i64>) {
        let t = match self.topics.get_mut(topic) {
            Some(t) => t,
            None => self.topics.entry(topic.to_string()).or_default(),
        };
        t.received += 1;
        t.last_received_ns = Some(received_ns);
        t.recent_ns.push_back(received_ns);
        while t
            .recent_ns
            .front()
            .is_some_and(|&x| x <= received_ns - 1_000_000_000)
        {
            t.recent_ns.pop_front();
        }
        t.last_latency_ms = stamp_ns.map(|s| received_ns.saturating_sub(s) as f64 * 1e-6);
        if let Some(l) = t.last_latency_ms {
            while t.latencies.back().is_some_and(|&(_, b)| b <= l) {
                t.latencies.pop_back();
            }
            t.latencies.push_back((received_ns, l));
        }
        while t
            .latencies
            .front()
            .is_some_and(|&(x, _)| x <= received_ns - 1_000_000_000)
        {
            t.latencies.pop_front();
        }
        t.max_latency_ms = t.latencies.front().map_or(0.0, |&(_, l)| l.max(0.0));
    }

    /// Counts a refused message on `topic`.
    pub fn reject(&mut self, topic: &str, cause: &str) {
        *self
            .topics
            .entry(topic.to_string())
            .or_default()
            .rejected
            .entry(cause.to_string())
            .or_default() += 1;
    }

    /// Replaces the alive set; returns (joined, left) nodes since the last update.
    pub fn set_alive(&mut self, now_alive: BTreeSet<String>) -> (Vec<String>, Vec<String>) {
        let joined: Vec<String> = now_alive.difference(&self.alive).cloned().collect();
        let left: Vec<String> = self.alive.difference(&now_alive).cloned().collect();
        for n in &left {
            self.lost.insert(n.clone());
        }
        for n in &joined {
            self.lost.remove(n);
        }
        self.alive = now_alive;
        (joined, left)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_latency_and_liveness() {
        let mut l = LinkHealth::default();
        for i in 0..30 {
            let t = 5_000_000_000 + i * 33_333_333;
            l.accept("sensor/points", t, Some(t - 2_000_000));
        }
        l.reject("sensor/points", "garbage bytes");
        let h = &l.topics["sensor/points"];
        assert_eq!(h.received, 30);
        assert_eq!(h.rejected_total(), 1);
        assert!((h.rate_hz(6_000_000_000) - 30.0).abs() < 1.5);
        assert!((h.last_latency_ms.unwrap_or(0.0) - 2.0).abs() < 1e-9);
        let (joined, left) = l.set_alive(["sim".to_string(), "perceive".to_string()].into());
        assert_eq!((joined.len(), left.len()), (2, 0));
        let (_, left) = l.set_alive(["sim".to_string()].into());
        assert_eq!(left, vec!["perceive".to_string()]);
        assert!(l.lost.contains("perceive"));
    }

    #[test]
    fn max_latency_is_the_maximum_of_the_last_second() {
        // Seeded pseudo-random latencies at uneven arrival times, against a rescan of the window.
        let mut l = LinkHealth::default();
        let mut seen: Vec<(i64, f64)> = Vec::new();
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut t = 1_000_000_000_i64;
        for _ in 0..5000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            t += (state % 3_000_000) as i64;
            let latency_ns = (state >> 20) % 50_000_000;
            l.accept("robot/state", t, Some(t - latency_ns as i64));
            seen.push((t, latency_ns as f64 * 1e-6));
            let brute = seen
                .iter()
                .filter(|&&(r, _)| r > t - 1_000_000_000)
                .map(|&(_, v)| v)
                .fold(0.0, f64::max);
            // The same sample's value, so bit for bit equal.
            assert_eq!(
                l.topics["robot/state"].max_latency_ms.to_bits(),
                brute.to_bits(),
                "at {t}"
            );
        }
    }
}
