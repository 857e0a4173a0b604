//! [`TfBuffer`]: the transforms heard on `/tf` and `/tf_static`, resolved to `a_from_b` at a
//! stamp through the tree of frames, as tf2 does: each child has one parent; a dynamic edge is
//! interpolated between the samples around the stamp (translation linearly, rotation by slerp)
//! and never extrapolated beyond a tolerance; a static edge holds at every stamp.

use std::collections::{BTreeMap, VecDeque};

use nalgebra::Isometry3;

use super::msgs::TransformStamped;

/// How far back a dynamic edge is kept (tf2's default cache is 10 s): a cloud whose capture and
/// delivery took long still finds its sensor pose.
const EDGE_HISTORY_NS: i64 = 10_000_000_000;
/// At most this many samples per edge (10 s at 2 kHz), whatever the stamps say.
const EDGE_HISTORY_MAX: usize = 20_000;

/// Why a transform could not be resolved. Each names the frames.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TfError {
    /// A frame nobody has published.
    #[error("frame {0:?} is unknown to /tf and /tf_static")]
    UnknownFrame(String),
    /// Both frames are known but not in one tree.
    #[error("frames {from:?} and {to:?} are not connected in the TF tree")]
    NotConnected {
        /// Target frame.
        from: String,
        /// Source frame.
        to: String,
    },
    /// The stamp lies outside what an edge holds (beyond the tolerance).
    #[error("{parent} → {child}: no transform near {stamp_ns} ns (held {oldest_ns}..{newest_ns})")]
    OutOfRange {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
        /// The stamp asked for.
        stamp_ns: i64,
        /// Oldest sample.
        oldest_ns: i64,
        /// Newest sample.
        newest_ns: i64,
    },
    /// A frame would be its own ancestor (a loop in what was published).
    #[error("the TF tree has a loop through {0:?}")]
    Loop(String),
}

/// `(ancestor, ancestor_from_frame)` up a frame's chain.
type Ancestors = Vec<(String, Isometry3<f64>)>;

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    is_static: bool,
    samples: VecDeque<(i64, Isometry3<f64>)>,
}

/// The TF tree as heard.
#[derive(Debug, Clone)]
pub struct TfBuffer {
    edges: BTreeMap<String, Edge>,
    tolerance_ns: i64,
}

impl TfBuffer {
    /// An empty buffer that serves a stamp up to `tolerance_ns` beyond an edge's newest or oldest
    /// sample (with the nearest sample).
    pub fn new(tolerance_ns: i64) -> Self {
        Self {
            edges: BTreeMap::new(),
            tolerance_ns: tolerance_ns.max(0),
        }
    }

    /// Adds transforms from `/tf` (`is_static` false) or `/tf_static` (true). A child that
    /// changes parent starts a new history.
    pub fn insert(&mut self, transforms: &[TransformStamped], is_static: bool) {
        for t in transforms {
            let edge = self
                .edges
                .entry(t.child_frame_id.clone())
                .or_insert_with(|| Edge {
                    parent: t.header.frame_id.clone(),
                    is_static,
                    samples: VecDeque::new(),
                });
            if edge.parent != t.header.frame_id || edge.is_static != is_static {
                edge.parent.clone_from(&t.header.frame_id);
                edge.is_static = is_static;
                edge.samples.clear();
            }
            if is_static {
                edge.samples.clear();
            }
            let at = edge
                .samples
                .partition_point(|(s, _)| *s <= t.header.stamp_ns);
            edge.samples
                .insert(at, (t.header.stamp_ns, t.parent_from_child));
            let newest = edge.samples.back().map_or(i64::MIN, |(s, _)| *s);
            while edge.samples.len() > EDGE_HISTORY_MAX
                || edge
                    .samples
                    .front()
                    .is_some_and(|(s, _)| newest.saturating_sub(*s) > EDGE_HISTORY_NS)
            {
                edge.samples.pop_front();
            }
        }
    }

    fn edge_at(&self, child: &str, edge: &Edge, stamp_ns: i64) -> Result<Isometry3<f64>, TfError> {
        let (Some(&(oldest, first)), Some(&(newest, last))) =
            (edge.samples.front(), edge.samples.back())
        else {
            return Err(TfError::UnknownFrame(child.to_string()));
        };
        if edge.is_static {
            return Ok(last);
        }
        let out_of_range = || TfError::OutOfRange {
            parent: edge.parent.clone(),
            child: child.to_string(),
            stamp_ns,
            oldest_ns: oldest,
            newest_ns: newest,
        };
        if stamp_ns <= oldest {
            return if oldest - stamp_ns <= self.tolerance_ns {
                Ok(first)
            } else {
                Err(out_of_range())
            };
        }
        if stamp_ns >= newest {
            return if stamp_ns - newest <= self.tolerance_ns {
                Ok(last)
            } else {
                Err(out_of_range())
            };
        }
        let after = edge.samples.partition_point(|(s, _)| *s < stamp_ns);
        match (
            edge.samples.get(after.wrapping_sub(1)),
            edge.samples.get(after),
        ) {
            (Some(&(t0, a)), Some(&(t1, b))) if t1 > t0 => {
                let f = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
                Ok(a.lerp_slerp(&b, f))
            }
            (_, Some(&(_, b))) => Ok(b),
            _ => Err(out_of_range()),
        }
    }

    /// The root and every ancestor of `frame` with `ancestor_from_frame`, nearest first.
    fn to_root(&self, frame: &str, stamp_ns: i64) -> Result<(String, Ancestors), TfError> {
        let mut chain = Vec::new();
        let mut current = frame.to_string();
        let mut acc = Isometry3::identity();
        while let Some(edge) = self.edges.get(&current) {
            if chain.len() > self.edges.len() {
                return Err(TfError::Loop(frame.to_string()));
            }
            acc = self.edge_at(&current, edge, stamp_ns)? * acc;
            current.clone_from(&edge.parent);
            chain.push((current.clone(), acc));
        }
        Ok((current, chain))
    }

    /// `frame` and its ancestors as published so far, nearest first (stops at a loop).
    pub fn chain(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        let mut current = frame;
        while let Some(edge) = self.edges.get(current) {
            if out.len() > self.edges.len() || out.contains(&edge.parent) {
                break;
            }
            out.push(edge.parent.clone());
            current = &edge.parent;
        }
        out
    }

    /// Whether any transform names `frame` (as parent or child).
    pub fn known(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// `target_from_source` at `stamp_ns` (e.g. `world_from_sensor` with target `world`).
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp_ns: i64,
    ) -> Result<Isometry3<f64>, TfError> {
        for f in [target, source] {
            if !self.known(f) {
                return Err(TfError::UnknownFrame(f.to_string()));
            }
        }
        if target == source {
            return Ok(Isometry3::identity());
        }
        let (source_root, source_chain) = self.to_root(source, stamp_ns)?;
        let (target_root, target_chain) = self.to_root(target, stamp_ns)?;
        if source_root != target_root {
            return Err(TfError::NotConnected {
                from: target.to_string(),
                to: source.to_string(),
            });
        }
        // ancestor_from_source with the nearest common ancestor; target itself may be it.
        let ancestor_from_target = |ancestor: &str| -> Option<Isometry3<f64>> {
            if ancestor == target {
                return Some(Isometry3::identity());
            }
            target_chain
                .iter()
                .find(|(a, _)| a == ancestor)
                .map(|(_, t)| *t)
        };
        let mut candidates = vec![(source.to_string(), Isometry3::identity())];
        candidates.extend(source_chain);
        for (ancestor, ancestor_from_source) in candidates {
            if let Some(ancestor_from_target) = ancestor_from_target(&ancestor) {
                return Ok(ancestor_from_target.inverse() * ancestor_from_source);
            }
        }
        Err(TfError::NotConnected {
            from: target.to_string(),
            to: source.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;
    use crate::ros2::msgs::Header;

    fn tf(parent: &str, child: &str, stamp_ns: i64, pose: Isometry3<f64>) -> TransformStamped {
        TransformStamped {
            header: Header {
                stamp_ns,
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            parent_from_child: pose,
        }
    }

    #[test]
    fn a_chain_resolves_to_the_product_and_interpolates_in_time() {
        let odom = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
        );
        let camera = Isometry3::translation(0.0, 0.0, 0.5);
        let mut buf = TfBuffer::new(50_000_000);
        buf.insert(&[tf("base_link", "camera_link", 0, camera)], true);
        buf.insert(
            &[
                tf("world", "base_link", 1_000, odom),
                tf(
                    "world",
                    "base_link",
                    3_000,
                    Isometry3::translation(3.0, 0.0, 0.0) * odom,
                ),
            ],
            false,
        );
        let at = |t| buf.lookup("world", "camera_link", t).expect("resolves");
        assert!((at(1_000).to_homogeneous() - (odom * camera).to_homogeneous()).norm() < 1e-12);
        let mid = at(2_000);
        let expected = Isometry3::translation(1.5, 0.0, 0.0) * odom * camera;
        assert!((mid.to_homogeneous() - expected.to_homogeneous()).norm() < 1e-12);
        // The inverse lookup and one through the common ancestor.
        let back = buf.lookup("camera_link", "world", 1_000).expect("resolves");
        assert!(
            (back.to_homogeneous() - (odom * camera).inverse().to_homogeneous()).norm() < 1e-12
        );
        let cam_in_base = buf
            .lookup("base_link", "camera_link", 1_000)
            .expect("resolves");
        assert!((cam_in_base.to_homogeneous() - camera.to_homogeneous()).norm() < 1e-12);
    }

    #[test]
    fn unknown_broken_and_stale_chains_are_named() {
        let mut buf = TfBuffer::new(10);
        buf.insert(
            &[tf("world", "base_link", 100, Isometry3::identity())],
            false,
        );
        buf.insert(
            &[tf("map", "camera_link", 100, Isometry3::identity())],
            false,
        );
        assert_eq!(
            buf.lookup("world", "lidar", 100),
            Err(TfError::UnknownFrame("lidar".into()))
        );
        assert!(matches!(
            buf.lookup("world", "camera_link", 100),
            Err(TfError::NotConnected { .. })
        ));
        assert!(matches!(
            buf.lookup("world", "base_link", 1_000),
            Err(TfError::OutOfRange { .. })
        ));
        assert!(buf.lookup("world", "base_link", 105).is_ok());
    }
}
