//! [`SensorPoseHistory`]: `world_from_sensor` from recent robot states, looked up by stamp, so
//! a cloud or an estimate is placed with the camera pose of its own capture.

use std::collections::VecDeque;

use nalgebra::Isometry3;

/// The frame id of a cloud that is already in world coordinates (DESIGN §2).
pub const WORLD_FRAME: &str = "world";

/// Recent `(stamp_ns, world_from_sensor)` of the robot states, in stamp order (a reordered
/// state is slotted in, after equal stamps), at most `capacity` of them (the oldest stamp goes
/// first).
#[derive(Debug, Clone)]
pub struct SensorPoseHistory {
    entries: VecDeque<(i64, Isometry3<f64>)>,
    capacity: usize,
}

impl SensorPoseHistory {
    /// An empty history keeping at most `capacity` poses (at least one).
    pub fn new(capacity: usize) -> Self {
        Self {
            entries: VecDeque::with_capacity(capacity.clamp(1, 4096)),
            capacity: capacity.max(1),
        }
    }

    /// Files a robot state's `world_from_sensor` at its stamp (ns). O(log n) to find the slot.
    pub fn insert(&mut self, stamp_ns: i64, world_from_sensor: Isometry3<f64>) {
        let at = self.entries.partition_point(|&(t, _)| t <= stamp_ns);
        self.entries.insert(at, (stamp_ns, world_from_sensor));
        if self.entries.len() > self.capacity {
            self.entries.pop_front();
        }
    }

    /// `world_from_sensor` at `stamp_ns`: of the robot state nearest in time (of equally near
    /// ones the older). Stamp 0 means unstamped: the newest pose is the best guess (a cloud
    /// without a stamp was just received). `None` before any robot state.
    pub fn world_from_sensor_at(&self, stamp_ns: i64) -> Option<Isometry3<f64>> {
        if stamp_ns == 0 {
            return self.entries.back().map(|(_, w)| *w);
        }
        nearest_in_stamp_order(&self.entries, stamp_ns)
            .and_then(|i| self.entries.get(i))
            .map(|(_, w)| *w)
    }

    /// Where a cloud in frame `frame_id` stamped `stamp_ns` sits: a cloud already in `world`
    /// at the identity, any other (the sensor's) with [`Self::world_from_sensor_at`] its stamp.
    /// `None` for a sensor cloud before any robot state.
    pub fn world_from_cloud(&self, frame_id: &str, stamp_ns: i64) -> Option<Isometry3<f64>> {
        if frame_id == WORLD_FRAME {
            Some(Isometry3::identity())
        } else {
            self.world_from_sensor_at(stamp_ns)
        }
    }

    /// How many poses are held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no pose is held yet.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// Index of the entry of `history` (sorted by stamp) nearest to `stamp_ns`; of equally near
/// ones the oldest, as a scan would pick. O(log n).
fn nearest_in_stamp_order<T>(history: &VecDeque<(i64, T)>, stamp_ns: i64) -> Option<usize> {
    let first_at_or_after = history.partition_point(|(t, _)| *t < stamp_ns);
    let before = first_at_or_after.checked_sub(1).and_then(|i| {
        let t = history.get(i)?.0;
        Some(history.partition_point(|(u, _)| *u < t))
    });
    let after = (first_at_or_after < history.len()).then_some(first_at_or_after);
    let distance = |i: usize| history.get(i).map_or(u64::MAX, |e| e.0.abs_diff(stamp_ns));
    match (before, after) {
        (Some(b), Some(a)) => Some(if distance(b) <= distance(a) { b } else { a }),
        (b, a) => b.or(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_stamp_matches_a_scan() {
        // Seeded stamps with duplicates and reordering, inserted the way `insert` does.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut history: VecDeque<(i64, usize)> = VecDeque::new();
        let mut arrivals: Vec<(i64, usize)> = Vec::new();
        for id in 0..400 {
            let stamp = (next() % 200) as i64 * 5;
            let at = history.partition_point(|&(t, _)| t <= stamp);
            history.insert(at, (stamp, id));
            arrivals.push((stamp, id));
            assert!(
                history
                    .iter()
                    .zip(history.iter().skip(1))
                    .all(|(a, b)| a.0 <= b.0)
            );
            for _ in 0..5 {
                let query = (next() % 1100) as i64 - 50;
                let got = nearest_in_stamp_order(&history, query).and_then(|i| history.get(i));
                // A scan over arrival order: among equally near stamps the oldest stamp, and of
                // equal stamps the one that arrived first.
                let best = arrivals.iter().map(|a| a.0.abs_diff(query)).min();
                let scan = arrivals
                    .iter()
                    .filter(|a| Some(a.0.abs_diff(query)) == best)
                    .min_by_key(|a| (a.0, a.1));
                assert_eq!(got, scan, "query {query}");
            }
        }
        assert_eq!(
            nearest_in_stamp_order(&VecDeque::<(i64, ())>::new(), 5),
            None
        );
    }

    #[test]
    fn an_unstamped_sample_is_placed_with_the_newest_pose_and_the_oldest_goes_first() {
        let pose = |x: f64| Isometry3::translation(x, 0.0, 0.0);
        let mut h = SensorPoseHistory::new(3);
        assert!(h.world_from_sensor_at(0).is_none());
        // Arrivals out of stamp order: 20 arrives last but is not the newest.
        h.insert(10, pose(1.0));
        h.insert(30, pose(3.0));
        h.insert(20, pose(2.0));
        // Issue #16's drift: the console placed an unstamped cloud with the oldest pose.
        assert_eq!(h.world_from_sensor_at(0), Some(pose(3.0)));
        assert_eq!(h.world_from_sensor_at(19), Some(pose(2.0)));
        assert_eq!(
            h.world_from_sensor_at(15),
            Some(pose(1.0)),
            "ties go to the older"
        );
        h.insert(40, pose(4.0));
        assert_eq!(h.len(), 3);
        assert_eq!(
            h.world_from_sensor_at(5),
            Some(pose(2.0)),
            "10 was dropped first"
        );
    }

    #[test]
    fn a_world_cloud_is_placed_at_the_identity_and_a_sensor_cloud_by_its_stamp() {
        let mut h = SensorPoseHistory::new(4);
        assert_eq!(h.world_from_cloud("sensor", 5), None);
        assert_eq!(
            h.world_from_cloud(WORLD_FRAME, 5),
            Some(Isometry3::identity())
        );
        let camera = Isometry3::translation(1.0, 2.0, 3.0);
        h.insert(5, camera);
        assert_eq!(h.world_from_cloud("sensor", 6), Some(camera));
        assert_eq!(
            h.world_from_cloud(WORLD_FRAME, 6),
            Some(Isometry3::identity())
        );
    }
}
