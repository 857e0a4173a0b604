//! [`PointCloud`]: the point set every module exchanges.

use nalgebra::{Isometry3, Point3, Vector3};

use super::CloudError;

/// A set of 3D points (m) in the frame `frame_id`, with optional unit normals and 8-bit colours.
///
/// Invariants, enforced by every constructor: every position and normal is finite, normals are
/// unit length, and attribute vectors have one entry per point. Points violating finiteness are
/// *dropped* and counted in [`PointCloud::non_finite_dropped`], so callers can report them.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud {
    frame_id: String,
    stamp_ns: i64,
    points: Vec<Point3<f64>>,
    normals: Option<Vec<Vector3<f64>>>,
    colors: Option<Vec<[u8; 3]>>,
    non_finite_dropped: usize,
}

impl PointCloud {
    /// A cloud of positions only; non-finite points are dropped and counted.
    pub fn new(frame_id: impl Into<String>, points: Vec<Point3<f64>>) -> Self {
        Self::sanitised(frame_id.into(), points, None, None)
    }

    /// A cloud with optional attributes. Fails only on length mismatches; points whose position
    /// or normal is non-finite (or whose normal is zero) are dropped and counted.
    pub fn from_parts(
        frame_id: impl Into<String>,
        points: Vec<Point3<f64>>,
        normals: Option<Vec<Vector3<f64>>>,
        colors: Option<Vec<[u8; 3]>>,
    ) -> Result<Self, CloudError> {
        let n = points.len();
        if let Some(normals) = &normals
            && normals.len() != n
        {
            return Err(CloudError::LengthMismatch {
                attribute: "normals",
                expected: n,
                got: normals.len(),
            });
        }
        if let Some(colors) = &colors
            && colors.len() != n
        {
            return Err(CloudError::LengthMismatch {
                attribute: "colors",
                expected: n,
                got: colors.len(),
            });
        }
        Ok(Self::sanitised(frame_id.into(), points, normals, colors))
    }

    /// Drops points with a non-finite position or a non-finite/zero normal; lengths must match.
    fn sanitised(
        frame_id: String,
        points: Vec<Point3<f64>>,
        normals: Option<Vec<Vector3<f64>>>,
        colors: Option<Vec<[u8; 3]>>,
    ) -> Self {
        let n = points.len();
        let keep: Vec<bool> = (0..n)
            .map(|i| {
                let p_ok = points[i].coords.iter().all(|c| c.is_finite());
                let n_ok = normals.as_ref().is_none_or(|ns| {
                    let v = ns[i];
                    v.iter().all(|c| c.is_finite()) && v.norm_squared() > 0.0
                });
                p_ok && n_ok
            })
            .collect();
        let dropped = keep.iter().filter(|k| !**k).count();
        let filter = |i: &usize| keep[*i];
        let (points, normals, colors) = if dropped == 0 {
            (
                points,
                normals.map(|ns| ns.into_iter().map(unit).collect()),
                colors,
            )
        } else {
            (
                (0..n).filter(filter).map(|i| points[i]).collect(),
                normals.map(|ns| (0..n).filter(filter).map(|i| unit(ns[i])).collect()),
                colors.map(|cs| (0..n).filter(filter).map(|i| cs[i]).collect()),
            )
        };
        Self {
            frame_id,
            stamp_ns: 0,
            points,
            normals,
            colors,
            non_finite_dropped: dropped,
        }
    }

    /// Sets the acquisition time stamp (ns since the Unix epoch, DESIGN §2).
    #[must_use]
    pub fn with_stamp_ns(mut self, stamp_ns: i64) -> Self {
        self.stamp_ns = stamp_ns;
        self
    }

    /// Attaches normals (one per point); non-finite or zero normals drop their points.
    pub fn with_normals(self, normals: Vec<Vector3<f64>>) -> Result<Self, CloudError> {
        let dropped_before = self.non_finite_dropped;
        let mut out = Self::from_parts(self.frame_id, self.points, Some(normals), self.colors)?;
        out.stamp_ns = self.stamp_ns;
        out.non_finite_dropped += dropped_before;
        Ok(out)
    }

    /// The frame the positions are expressed in.
    pub fn frame_id(&self) -> &str {
        &self.frame_id
    }
    /// Acquisition time (ns since the Unix epoch).
    pub fn stamp_ns(&self) -> i64 {
        self.stamp_ns
    }
    /// Positions (m).
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }
    /// Unit normals, if present.
    pub fn normals(&self) -> Option<&[Vector3<f64>]> {
        self.normals.as_deref()
    }
    /// Normals, or [`CloudError::MissingNormals`].
    pub fn require_normals(&self) -> Result<&[Vector3<f64>], CloudError> {
        self.normals.as_deref().ok_or(CloudError::MissingNormals)
    }
    /// Colours, if present.
    pub fn colors(&self) -> Option<&[[u8; 3]]> {
        self.colors.as_deref()
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// How many input points were dropped because a coordinate or normal was NaN or infinite.
    pub fn non_finite_dropped(&self) -> usize {
        self.non_finite_dropped
    }

    /// Fails with [`CloudError::TooFewPoints`] unless the cloud has at least `needed` points.
    pub fn require_at_least(&self, needed: usize) -> Result<(), CloudError> {
        if self.len() < needed {
            return Err(CloudError::TooFewPoints {
                needed,
                got: self.len(),
            });
        }
        Ok(())
    }

    /// The cloud expressed in another frame: `p_in_new = new_from_old * p_in_old`, normals
    /// rotated.
    #[must_use]
    pub fn transformed(
        &self,
        new_from_old: &Isometry3<f64>,
        new_frame_id: impl Into<String>,
    ) -> Self {
        Self {
            frame_id: new_frame_id.into(),
            stamp_ns: self.stamp_ns,
            points: self.points.iter().map(|p| new_from_old * p).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|ns| ns.iter().map(|n| new_from_old.rotation * n).collect()),
            colors: self.colors.clone(),
            non_finite_dropped: self.non_finite_dropped,
        }
    }

    /// The sub-cloud at `indices` (in that order); attributes follow.
    #[must_use]
    pub fn select(&self, indices: &[usize]) -> Self {
        Self {
            frame_id: self.frame_id.clone(),
            stamp_ns: self.stamp_ns,
            points: indices.iter().map(|&i| self.points[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|ns| indices.iter().map(|&i| ns[i]).collect()),
            colors: self
                .colors
                .as_ref()
                .map(|cs| indices.iter().map(|&i| cs[i]).collect()),
            non_finite_dropped: self.non_finite_dropped,
        }
    }

    /// Axis-aligned bounds `(min, max)`, or `None` for an empty cloud.
    pub fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let first = *self.points.first()?;
        Some(
            self.points
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
        )
    }

    /// Mean of the positions, or `None` for an empty cloud.
    pub fn centroid(&self) -> Option<Point3<f64>> {
        if self.is_empty() {
            return None;
        }
        let sum: Vector3<f64> = self.points.iter().map(|p| p.coords).sum();
        Some(Point3::from(sum / self.len() as f64))
    }
}

/// Normalises `v` unless it is already unit to rounding: re-normalising a unit vector changes
/// its last bits, and FPFH's tie-breaks (equal angles) then differ from other implementations.
fn unit(v: Vector3<f64>) -> Vector3<f64> {
    if (v.norm_squared() - 1.0).abs() <= 4.0 * f64::EPSILON {
        v
    } else {
        v.normalize()
    }
}
