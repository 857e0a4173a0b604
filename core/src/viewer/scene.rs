//! [`SceneContent`]: what the authority side publishes on `spirit/<robot>/scene` (DESIGN §4) as
//! a `foxglove.SceneUpdate`, so every viewer draws the perceived partition, the fixture target
//! the authority applies and the covariance glyphs (paper Fig. 5) from one source instead of
//! rebuilding them — and the Foxglove app draws the same message as it is.
//!
//! Entities, all in the `world` frame:
//! - `spirit/partition` and `spirit/fixture_target`: an axis triad each (three arrows, red x,
//!   green y, blue z); the first arrow's pose *is* the pose (`world_from_partition`, `s_a`).
//! - `spirit/covariance`: four spheres — the k-σ translation ellipsoid, then the rotation
//!   ellipses at the tips of the target's x, y, z axes (flat: one size 0) — oriented by the
//!   principal axes, sized `2 k √λ`; none when Σ is not valid. Metadata `k_sigma` (the σ
//!   multiple) and `estimate_stamp_ns` (the estimate drawn).
//!
//! Pure: no I/O.

use foxglove::messages::{
    ArrowPrimitive, Color, KeyValuePair, Pose, Quaternion as FoxQuaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3 as FoxVector3,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::lie::covariance_glyph::{Ellipsoid, estimate_glyphs};
use crate::msg::MsgError;

/// Entity ids.
pub const PARTITION_ENTITY: &str = "spirit/partition";
/// The fixture target's entity.
pub const FIXTURE_TARGET_ENTITY: &str = "spirit/fixture_target";
/// The covariance glyphs' entity.
pub const COVARIANCE_ENTITY: &str = "spirit/covariance";

/// Length of the glyphs' axes and of the drawn triads (m): the tips carry the rotation
/// ellipses (the console and the bridge draw at this length).
pub const GLYPH_AXIS_M: f64 = 0.15;

/// The covariance glyphs of one estimate (paper Fig. 5).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneGlyphs {
    /// The k-σ translation ellipsoid at the fixture target.
    pub translation: Ellipsoid,
    /// The rotation ellipses at the tips of the target's x, y, z axes.
    pub rotation: [Ellipsoid; 3],
}

impl SceneGlyphs {
    /// The same glyphs at `k` σ instead of `from_k` (radii scale with k).
    #[must_use]
    pub fn at_k(&self, from_k: f64, k: f64) -> Self {
        let s = if from_k > 0.0 { k / from_k } else { 1.0 };
        let scale = |e: &Ellipsoid| Ellipsoid {
            radii_m: e.radii_m * s,
            ..e.clone()
        };
        Self {
            translation: scale(&self.translation),
            rotation: [
                scale(&self.rotation[0]),
                scale(&self.rotation[1]),
                scale(&self.rotation[2]),
            ],
        }
    }
}

/// The scene of one authority tick.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneContent {
    /// When (ns): the tick's time.
    pub stamp_ns: i64,
    /// The estimate drawn (its cloud's capture, ns).
    pub estimate_stamp_ns: i64,
    /// `world_from_partition`: where perception puts the mode's partition (the camera pose at
    /// the estimate's capture).
    pub world_from_partition: Isometry3<f64>,
    /// `s_a`, the fixture target the authority applied at this tick.
    pub fixture_target: Isometry3<f64>,
    /// The σ multiple of the glyphs.
    pub k_sigma: f64,
    /// The glyphs; `None` when the estimate's Σ is not valid (viewers clear theirs).
    pub glyphs: Option<SceneGlyphs>,
}

impl SceneContent {
    /// The scene of an estimate with `covariance` (None: Σ not valid), placed at
    /// `world_from_partition` with target `fixture_target`, glyphs at `k_sigma`.
    pub fn of(
        stamp_ns: i64,
        estimate_stamp_ns: i64,
        world_from_partition: Isometry3<f64>,
        fixture_target: Isometry3<f64>,
        covariance: Option<&nalgebra::Matrix6<f64>>,
        k_sigma: f64,
    ) -> Self {
        let glyphs = covariance
            .filter(|c| c.iter().all(|v| v.is_finite()))
            .and_then(|c| {
                estimate_glyphs(
                    c,
                    &world_from_partition,
                    &fixture_target,
                    GLYPH_AXIS_M,
                    k_sigma,
                )
                .ok()
            })
            .map(|(translation, rotation)| SceneGlyphs {
                translation,
                rotation,
            });
        Self {
            stamp_ns,
            estimate_stamp_ns,
            world_from_partition,
            fixture_target,
            k_sigma,
            glyphs,
        }
    }

    /// As a `foxglove.SceneUpdate` (the module's entities).
    pub fn to_scene_update(&self) -> SceneUpdate {
        let stamp = timestamp(self.stamp_ns);
        let entity = |id: &str| SceneEntity {
            timestamp: Some(stamp),
            frame_id: crate::viewer::WORLD_FRAME.into(),
            id: id.into(),
            ..SceneEntity::default()
        };
        let mut partition = entity(PARTITION_ENTITY);
        partition.arrows = triad(&self.world_from_partition, GLYPH_AXIS_M * 1.5);
        let mut target = entity(FIXTURE_TARGET_ENTITY);
        target.arrows = triad(&self.fixture_target, GLYPH_AXIS_M);
        let mut covariance = entity(COVARIANCE_ENTITY);
        covariance.metadata = vec![
            KeyValuePair {
                key: "k_sigma".into(),
                value: format!("{}", self.k_sigma),
            },
            KeyValuePair {
                key: "estimate_stamp_ns".into(),
                value: self.estimate_stamp_ns.to_string(),
            },
        ];
        if let Some(g) = &self.glyphs {
            covariance.spheres = std::iter::once((&g.translation, 0.35))
                .chain(g.rotation.iter().map(|e| (e, 0.6)))
                .map(|(e, alpha)| sphere(e, alpha))
                .collect();
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![partition, target, covariance],
        }
    }

    /// From a `foxglove.SceneUpdate` made by [`SceneContent::to_scene_update`]; an update
    /// missing an entity or carrying a malformed one is refused by name.
    pub fn from_scene_update(m: &SceneUpdate) -> Result<Self, MsgError> {
        let invalid = |field: &'static str, problem: String| MsgError::Invalid {
            message: "foxglove.SceneUpdate",
            field,
            problem,
        };
        let find = |id: &'static str| {
            m.entities
                .iter()
                .find(|e| e.id == id)
                .ok_or_else(|| invalid("scene.entities", format!("no `{id}` entity")))
        };
        let pose_of = |id: &'static str| -> Result<Isometry3<f64>, MsgError> {
            let e = find(id)?;
            let arrow = e
                .arrows
                .first()
                .ok_or_else(|| invalid("scene.entities", format!("`{id}` has no arrow")))?;
            isometry(arrow.pose.as_ref()).ok_or_else(|| {
                invalid(
                    "scene.entities",
                    format!("`{id}`'s pose is not a rigid pose"),
                )
            })
        };
        let partition = find(PARTITION_ENTITY)?;
        let stamp_ns = stamp(partition.timestamp.as_ref());
        let world_from_partition = pose_of(PARTITION_ENTITY)?;
        let fixture_target = pose_of(FIXTURE_TARGET_ENTITY)?;
        let covariance = find(COVARIANCE_ENTITY)?;
        let meta = |key: &str| {
            covariance
                .metadata
                .iter()
                .find(|kv| kv.key == key)
                .map(|kv| kv.value.as_str())
        };
        let k_sigma: f64 = meta("k_sigma")
            .and_then(|v| v.parse().ok())
            .filter(|k: &f64| k.is_finite() && *k > 0.0)
            .ok_or_else(|| invalid("scene.k_sigma", "missing or not a positive number".into()))?;
        let estimate_stamp_ns: i64 = meta("estimate_stamp_ns")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| {
                invalid(
                    "scene.estimate_stamp_ns",
                    "missing or not an integer".into(),
                )
            })?;
        let glyphs = match covariance.spheres.as_slice() {
            [] => None,
            [t, x, y, z] => {
                let e = |s: &SpherePrimitive| {
                    ellipsoid(s).ok_or_else(|| {
                        invalid("scene.spheres", "a glyph with a bad pose or size".into())
                    })
                };
                Some(SceneGlyphs {
                    translation: e(t)?,
                    rotation: [e(x)?, e(y)?, e(z)?],
                })
            }
            other => {
                return Err(invalid(
                    "scene.spheres",
                    format!("{} glyphs, expected 4 or none", other.len()),
                ));
            }
        };
        Ok(Self {
            stamp_ns,
            estimate_stamp_ns,
            world_from_partition,
            fixture_target,
            k_sigma,
            glyphs,
        })
    }
}

fn timestamp(ns: i64) -> Timestamp {
    let ns = ns.max(0);
    Timestamp::new(
        u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
        (ns % 1_000_000_000) as u32,
    )
}

fn stamp(t: Option<&Timestamp>) -> i64 {
    t.map_or(0, |t| {
        i64::from(t.sec()) * 1_000_000_000 + i64::from(t.nsec())
    })
}

fn pose(p: &Isometry3<f64>) -> Pose {
    let (t, q) = (p.translation.vector, p.rotation.quaternion());
    Pose {
        position: Some(FoxVector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        orientation: Some(FoxQuaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

/// A finite pose with a quaternion within 1 % of unit length (renormalised), else `None`.
fn isometry(p: Option<&Pose>) -> Option<Isometry3<f64>> {
    let p = p?;
    let (t, q) = (p.position.as_ref()?, p.orientation.as_ref()?);
    let values = [t.x, t.y, t.z, q.x, q.y, q.z, q.w];
    if !values.iter().all(|v| v.is_finite()) {
        return None;
    }
    let q = nalgebra::Quaternion::new(q.w, q.x, q.y, q.z);
    if (q.norm() - 1.0).abs() > 0.01 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Three arrows along `p`'s x, y, z (an arrow points along its pose's +x).
fn triad(p: &Isometry3<f64>, length_m: f64) -> Vec<ArrowPrimitive> {
    let turns = [
        UnitQuaternion::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
    ];
    let colours = [(0.9, 0.2, 0.2), (0.2, 0.8, 0.3), (0.25, 0.4, 0.95)];
    turns
        .iter()
        .zip(colours)
        .map(|(turn, (r, g, b))| ArrowPrimitive {
            pose: Some(pose(&Isometry3::from_parts(
                p.translation,
                p.rotation * turn,
            ))),
            shaft_length: length_m * 0.8,
            shaft_diameter: length_m * 0.06,
            head_length: length_m * 0.2,
            head_diameter: length_m * 0.12,
            color: Some(Color { r, g, b, a: 1.0 }),
        })
        .collect()
}

fn sphere(e: &Ellipsoid, alpha: f64) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(pose(&Isometry3::from_parts(
            Translation3::from(e.center_in_world.coords),
            e.rotation(),
        ))),
        size: Some(FoxVector3 {
            x: 2.0 * e.radii_m.x,
            y: 2.0 * e.radii_m.y,
            z: 2.0 * e.radii_m.z,
        }),
        color: Some(Color {
            r: 0.2,
            g: 0.75,
            b: 0.45,
            a: alpha,
        }),
    }
}

fn ellipsoid(s: &SpherePrimitive) -> Option<Ellipsoid> {
    let p = isometry(s.pose.as_ref())?;
    let size = s.size.as_ref()?;
    let radii = Vector3::new(size.x, size.y, size.z) / 2.0;
    if !radii.iter().all(|r| r.is_finite() && *r >= 0.0) {
        return None;
    }
    Some(Ellipsoid {
        center_in_world: Point3::from(p.translation.vector),
        axes: p.rotation.to_rotation_matrix().into_inner(),
        radii_m: radii,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;

    fn content(valid: bool) -> SceneContent {
        let partition = Isometry3::from_parts(
            Translation3::new(1.0, -0.5, 0.8),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
        );
        let target = partition * Isometry3::translation(0.05, 0.0, 0.1);
        let mut cov = Matrix6::from_diagonal(&nalgebra::Vector6::new(
            4e-6, 1e-6, 9e-6, 1e-4, 4e-4, 2.5e-5,
        ));
        cov[(0, 1)] = 1e-6;
        cov[(1, 0)] = 1e-6;
        SceneContent::of(
            1_700_000_000_123_456_789,
            1_700_000_000_000_000_000,
            partition,
            target,
            valid.then_some(&cov),
            3.0,
        )
    }

    #[test]
    fn a_scene_round_trips_through_its_scene_update() {
        for valid in [true, false] {
            let c = content(valid);
            assert_eq!(c.glyphs.is_some(), valid);
            let back = SceneContent::from_scene_update(&c.to_scene_update()).expect("decodes");
            assert_eq!(back.stamp_ns, c.stamp_ns);
            assert_eq!(back.estimate_stamp_ns, c.estimate_stamp_ns);
            assert!((back.k_sigma - 3.0).abs() < 1e-12);
            for (a, b) in [
                (back.world_from_partition, c.world_from_partition),
                (back.fixture_target, c.fixture_target),
            ] {
                assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
                assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
            }
            let (Some(g), Some(h)) = (&back.glyphs, &c.glyphs) else {
                assert!(back.glyphs.is_none());
                continue;
            };
            for (a, b) in std::iter::once((&g.translation, &h.translation))
                .chain(g.rotation.iter().zip(&h.rotation))
            {
                assert!((a.center_in_world - b.center_in_world).norm() < 1e-12);
                assert!((a.radii_m - b.radii_m).norm() < 1e-12);
                // The same principal axes, up to each axis's sign.
                for i in 0..3 {
                    let dot = a.axes.column(i).dot(&b.axes.column(i)).abs();
                    assert!((dot - 1.0).abs() < 1e-9, "axis {i}: {dot}");
                }
            }
        }
    }

    #[test]
    fn glyphs_rescale_to_a_viewers_sigma_multiple() {
        let c = content(true);
        let g = c.glyphs.as_ref().expect("glyphs");
        let at_2 = g.at_k(3.0, 2.0);
        assert!((at_2.translation.radii_m - g.translation.radii_m * (2.0 / 3.0)).norm() < 1e-15);
        // And equals what the glyph function gives at 2 σ directly.
        let mut cov = Matrix6::from_diagonal(&nalgebra::Vector6::new(
            4e-6, 1e-6, 9e-6, 1e-4, 4e-4, 2.5e-5,
        ));
        cov[(0, 1)] = 1e-6;
        cov[(1, 0)] = 1e-6;
        let direct = SceneContent::of(
            0,
            0,
            c.world_from_partition,
            c.fixture_target,
            Some(&cov),
            2.0,
        );
        let d = direct.glyphs.expect("glyphs");
        for (a, b) in std::iter::once((&at_2.translation, &d.translation))
            .chain(at_2.rotation.iter().zip(&d.rotation))
        {
            assert!((a.radii_m - b.radii_m).norm() < 1e-12);
        }
    }

    #[test]
    fn malformed_updates_are_refused_by_name() {
        let good = content(true).to_scene_update();
        let mut missing = good.clone();
        missing.entities.retain(|e| e.id != FIXTURE_TARGET_ENTITY);
        let e = SceneContent::from_scene_update(&missing).unwrap_err();
        assert!(e.to_string().contains("spirit/fixture_target"), "{e}");
        let mut nan = good.clone();
        if let Some(p) = nan.entities[0].arrows[0].pose.as_mut() {
            p.position = Some(FoxVector3 {
                x: f64::NAN,
                y: 0.0,
                z: 0.0,
            });
        }
        assert!(SceneContent::from_scene_update(&nan).is_err());
        let mut three = good.clone();
        three.entities[2].spheres.pop();
        let e = SceneContent::from_scene_update(&three).unwrap_err();
        assert!(e.to_string().contains("3 glyphs"), "{e}");
        let mut no_k = good;
        no_k.entities[2].metadata.clear();
        let e = SceneContent::from_scene_update(&no_k).unwrap_err();
        assert!(e.to_string().contains("k_sigma"), "{e}");
    }
}
