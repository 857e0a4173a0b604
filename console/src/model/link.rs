//! [`LinkHealth`]: per-topic message rates, latencies and decode errors, and which nodes are
//! alive — the console's view of the zenoh link. Nothing here knows a node's or a topic's name:
//! nodes are the liveliness tokens that are present (and those a [`Deployment`] requires), and a
//! topic is judged by its own rhythm ([`TopicHealth::state`]) or by the rate a deployment asks.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use spirit_core::msg::Topic;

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
    /// The last [`RHYTHM_INTERVALS`] intervals between messages (ns), for the topic's rhythm.
    intervals_ns: VecDeque<i64>,
}

/// Intervals a topic's rhythm is learned from.
pub const RHYTHM_INTERVALS: usize = 32;

/// How a topic stands against its own rhythm (and a deployment's minimum rate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TopicState {
    /// One message so far: no rhythm to judge it by.
    Once,
    /// Arriving as it has been.
    Live,
    /// Its newest message is `age_ns` old: more than [`LATE_INTERVALS`](spirit_core::viewer::rhythm::LATE_INTERVALS) typical intervals
    /// (`interval_ns`) plus [`LATE_GRACE_NS`](spirit_core::viewer::rhythm::LATE_GRACE_NS).
    Late {
        /// Age of the newest message (ns).
        age_ns: i64,
        /// The topic's typical interval (ns).
        interval_ns: i64,
    },
    /// Arriving, but under the rate the deployment requires.
    Slow {
        /// Rate over the last second (Hz).
        rate_hz: f64,
        /// The deployment's minimum (Hz).
        min_hz: f64,
    },
}

impl TopicState {
    /// True when the topic is as it should be (or too new to judge).
    pub fn is_healthy(&self) -> bool {
        matches!(self, Self::Once | Self::Live)
    }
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

    /// The topic's typical interval between messages (ns): the median of the last
    /// [`RHYTHM_INTERVALS`] (robust to the odd gap and burst). None before two messages.
    pub fn typical_interval_ns(&self) -> Option<i64> {
        let mut v: Vec<i64> = self.intervals_ns.iter().copied().collect();
        if v.is_empty() {
            return None;
        }
        let mid = v.len() / 2;
        Some(*v.select_nth_unstable(mid).1)
    }

    /// The topic's state at `now_ns`, by its own rhythm — late once its newest message is older
    /// than [`LATE_INTERVALS`](spirit_core::viewer::rhythm::LATE_INTERVALS) typical intervals plus [`LATE_GRACE_NS`](spirit_core::viewer::rhythm::LATE_GRACE_NS) (only for a `periodic`
    /// topic: an event stream's silence is not a fault) — and, when the deployment names one,
    /// by a minimum rate over the last second.
    pub fn state(&self, now_ns: i64, periodic: bool, min_hz: Option<f64>) -> TopicState {
        let Some(last) = self.last_received_ns else {
            return TopicState::Once;
        };
        let age_ns = now_ns.saturating_sub(last);
        if !periodic && min_hz.is_none() {
            return TopicState::Live;
        }
        if let Some(interval_ns) = self.typical_interval_ns().filter(|_| periodic) {
            if spirit_core::viewer::rhythm::is_late(age_ns, interval_ns) {
                return TopicState::Late {
                    age_ns,
                    interval_ns,
                };
            }
        } else if min_hz.is_none() {
            return TopicState::Once;
        }
        if let Some(min_hz) = min_hz {
            let rate_hz = self.rate_hz(now_ns);
            // A rate needs a second of messages before it means anything.
            if self.received > 1 && rate_hz < min_hz {
                return TopicState::Slow { rate_hz, min_hz };
            }
        }
        TopicState::Live
    }
}

/// What a deployment declares: nodes that must be alive and topics' minimum rates. Empty (the
/// default) means "whatever is there": every present node is shown, every topic is judged by its
/// own rhythm. `spirit-console --deployment FILE.toml`, or what the embedded demo starts.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// Node names (the `<node>` of `spirit/<robot>/alive/<node>`) that must be alive.
    #[serde(default)]
    pub nodes: BTreeSet<String>,
    /// Minimum rate (Hz) per topic suffix (`sensor/points = 5.0`).
    #[serde(default)]
    pub topics: BTreeMap<String, f64>,
}

impl Deployment {
    /// Parses a deployment file's text; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self, String> {
        let d: Self = toml::from_str(text).map_err(|e| format!("{source}: {e}"))?;
        if let Some((topic, hz)) = d
            .topics
            .iter()
            .find(|(_, hz)| !(hz.is_finite() && **hz > 0.0))
        {
            return Err(format!(
                "{source}: topics.\"{topic}\" = {hz}: a minimum rate must be a positive number of Hz"
            ));
        }
        if let Some(n) = d.nodes.iter().find(|n| n.is_empty() || n.contains('/')) {
            return Err(format!(
                "{source}: node {n:?}: a node name is one non-empty key segment (no '/')"
            ));
        }
        Ok(d)
    }
}

/// A node as the link panel shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum NodeState {
    /// Its liveliness token is present.
    Up,
    /// It was alive and its token went away at `last_seen_ns` (the last poll that saw it).
    Gone {
        /// Last time it was seen alive (ns, the console's clock).
        last_seen_ns: i64,
    },
    /// The deployment requires it and it was never seen.
    NeverSeen,
}

/// The link as the console sees it.
#[derive(Debug, Clone, Default)]
pub struct LinkHealth {
    /// Per topic suffix (`robot/state`, …), sorted.
    pub topics: BTreeMap<String, TopicHealth>,
    /// Nodes whose liveliness token is up.
    pub alive: BTreeSet<String>,
    /// Nodes seen alive once and now gone, with the last time they were seen (ns).
    pub lost: BTreeMap<String, i64>,
    /// What the deployment requires (empty: nothing beyond what is there).
    pub deployment: Deployment,
    /// The last poll that saw each alive node (ns).
    last_seen_ns: BTreeMap<String, i64>,
}

impl LinkHealth {
    /// Counts an accepted message on `topic`, received at `received_ns`, stamped `stamp_ns`.
    pub fn accept(&mut self, topic: &str, received_ns: i64, stamp_ns: Option<i64>) {
        let t = match self.topics.get_mut(topic) {
            Some(t) => t,
            None => self.topics.entry(topic.to_string()).or_default(),
        };
        t.received += 1;
        if let Some(prev) = t.last_received_ns {
            if t.intervals_ns.len() == RHYTHM_INTERVALS {
                t.intervals_ns.pop_front();
            }
            t.intervals_ns
                .push_back(received_ns.saturating_sub(prev).max(0));
        }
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

    /// Replaces the alive set seen by a poll at `now_ns`; returns (joined, left) nodes since the
    /// last poll. A node that left keeps the time of the last poll that saw it.
    pub fn set_alive(
        &mut self,
        now_alive: BTreeSet<String>,
        now_ns: i64,
    ) -> (Vec<String>, Vec<String>) {
        let joined: Vec<String> = now_alive.difference(&self.alive).cloned().collect();
        let left: Vec<String> = self.alive.difference(&now_alive).cloned().collect();
        for n in &left {
            let seen = self.last_seen_ns.remove(n).unwrap_or(now_ns);
            self.lost.insert(n.clone(), seen);
        }
        for n in &joined {
            self.lost.remove(n);
        }
        for n in &now_alive {
            self.last_seen_ns.insert(n.clone(), now_ns);
        }
        self.alive = now_alive;
        (joined, left)
    }

    /// Every node worth showing, by name: the alive ones, the gone ones and those the
    /// deployment requires. None are hard-coded: a ROS 2 robot's or a router deployment's nodes
    /// show as they are.
    pub fn nodes(&self) -> BTreeMap<&str, NodeState> {
        let mut out: BTreeMap<&str, NodeState> = self
            .deployment
            .nodes
            .iter()
            .map(|n| (n.as_str(), NodeState::NeverSeen))
            .collect();
        for (n, &last_seen_ns) in &self.lost {
            out.insert(n, NodeState::Gone { last_seen_ns });
        }
        for n in &self.alive {
            out.insert(n, NodeState::Up);
        }
        out
    }

    /// A topic's state at `now_ns` (its own rhythm and the deployment's minimum rate). spirit's
    /// event topics ([`Topic::is_periodic`]) are not judged by rhythm; a topic spirit does not
    /// know (a ROS 2 robot's) is.
    pub fn topic_state(&self, topic: &str, now_ns: i64) -> Option<TopicState> {
        let min_hz = self.deployment.topics.get(topic).copied();
        let periodic = Topic::from_suffix(topic).is_none_or(Topic::is_periodic);
        self.topics
            .get(topic)
            .map(|t| t.state(now_ns, periodic, min_hz))
    }

    /// Topics the deployment names that never arrived.
    pub fn missing_topics(&self) -> impl Iterator<Item = &str> {
        self.deployment
            .topics
            .keys()
            .filter(|t| self.topics.get(*t).is_none_or(|h| h.received == 0))
            .map(String::as_str)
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
        let (joined, left) = l.set_alive(["sim".to_string(), "perceive".to_string()].into(), 10);
        assert_eq!((joined.len(), left.len()), (2, 0));
        let (_, left) = l.set_alive(["sim".to_string(), "perceive".to_string()].into(), 20);
        assert!(left.is_empty());
        let (_, left) = l.set_alive(["sim".to_string()].into(), 30);
        assert_eq!(left, vec!["perceive".to_string()]);
        // Gone, with the last poll that saw it.
        assert_eq!(l.lost.get("perceive"), Some(&20));
        assert_eq!(
            l.nodes().get("perceive"),
            Some(&NodeState::Gone { last_seen_ns: 20 })
        );
        // Back: up again, no longer gone.
        l.set_alive(["sim".to_string(), "perceive".to_string()].into(), 40);
        assert_eq!(l.nodes().get("perceive"), Some(&NodeState::Up));
    }

    #[test]
    fn nodes_are_what_is_there_plus_what_the_deployment_requires() {
        let mut l = LinkHealth {
            deployment: Deployment::parse("nodes = [\"camera_driver\"]", "test").expect("parse"),
            ..LinkHealth::default()
        };
        // Nothing the console was built with: a ROS 2 robot's own names.
        l.set_alive(["ros2".to_string(), "router_bridge".to_string()].into(), 5);
        let nodes = l.nodes();
        assert_eq!(nodes.len(), 3);
        assert_eq!(nodes.get("ros2"), Some(&NodeState::Up));
        assert_eq!(nodes.get("camera_driver"), Some(&NodeState::NeverSeen));
        assert!(!nodes.contains_key("sensor"), "no hard-coded demo names");
    }

    #[test]
    fn a_topic_is_judged_by_its_own_rhythm() {
        let mut l = LinkHealth::default();
        // 7 Hz points (the router deployment of issue #20) and 1 kHz state.
        for i in 0..20 {
            l.accept("sensor/points", i * 142_857_142, None);
        }
        for i in 0..3000 {
            l.accept("robot/state", i * 1_000_000, None);
        }
        let last_points = 19 * 142_857_142;
        // Within 3 intervals + grace: live, whatever the rate.
        assert_eq!(
            l.topic_state("sensor/points", last_points + 600_000_000),
            Some(TopicState::Live)
        );
        // Past it: late, with its age and rhythm.
        match l.topic_state("sensor/points", last_points + 700_000_000) {
            Some(TopicState::Late {
                age_ns,
                interval_ns,
            }) => {
                assert_eq!(age_ns, 700_000_000);
                assert_eq!(interval_ns, 142_857_142);
            }
            other => panic!("expected late, got {other:?}"),
        }
        // The 1 kHz topic is late after 3 ms + grace, not after the points' 0.68 s.
        let last_state = 2999 * 1_000_000;
        assert!(matches!(
            l.topic_state("robot/state", last_state + 260_000_000),
            Some(TopicState::Late { .. })
        ));
        assert_eq!(
            l.topic_state("robot/state", last_state + 200_000_000),
            Some(TopicState::Live)
        );
        // One message: nothing to judge by.
        l.accept("camera/depth", 0, None);
        assert_eq!(
            l.topic_state("camera/depth", 10_000_000_000),
            Some(TopicState::Once)
        );
        // Events come when something happens: a quiet minute after a burst is not late.
        for i in 0..10 {
            l.accept("authority/events", i * 1_000_000, None);
        }
        assert_eq!(
            l.topic_state("authority/events", 60_000_000_000),
            Some(TopicState::Live)
        );
        // A topic spirit does not know (a ROS 2 robot's) is judged by its rhythm.
        for i in 0..10 {
            l.accept("ros/odom", i * 20_000_000, None);
        }
        assert!(matches!(
            l.topic_state("ros/odom", 2_000_000_000),
            Some(TopicState::Late { .. })
        ));
    }

    #[test]
    fn a_deployment_sets_minimum_rates_and_names_missing_topics() {
        let mut l = LinkHealth {
            deployment: Deployment::parse(
                "nodes = []\n[topics]\n\"sensor/points\" = 10.0\n\"camera/depth\" = 1.0\n",
                "d.toml",
            )
            .expect("parse"),
            ..LinkHealth::default()
        };
        for i in 0..20 {
            l.accept("sensor/points", i * 142_857_142, None);
        }
        let now = 19 * 142_857_142 + 1;
        match l.topic_state("sensor/points", now) {
            Some(TopicState::Slow { rate_hz, min_hz }) => {
                assert!((rate_hz - 7.0).abs() < 1.5, "{rate_hz}");
                assert!((min_hz - 10.0).abs() < 1e-12);
            }
            other => panic!("expected slow, got {other:?}"),
        }
        assert_eq!(l.missing_topics().collect::<Vec<_>>(), vec!["camera/depth"]);
    }

    #[test]
    fn bad_deployment_files_are_named_errors() {
        for (text, needle) in [
            ("nodes = 3", "d.toml"),
            ("[topics]\n\"sensor/points\" = -1.0", "positive"),
            ("[topics]\n\"sensor/points\" = nan", "positive"),
            ("nodes = [\"a/b\"]", "one non-empty key segment"),
            ("robots = []", "unknown field"),
        ] {
            let e = Deployment::parse(text, "d.toml").expect_err(text);
            assert!(e.contains(needle) && e.contains("d.toml"), "{text}: {e}");
        }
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
