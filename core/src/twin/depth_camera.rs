//! [`DepthCamera`]: a synthetic pinhole depth sensor that ray-casts the twin.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use super::{Bvh, TwinError};
use crate::cloud::PointCloud;

/// Pinhole intrinsics (pixels). Camera frame: the optical convention, x right, y down, z forward.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PinholeIntrinsics {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
}

impl PinholeIntrinsics {
    /// Square pixels, centred principal point, horizontal field of view `hfov_rad`.
    pub fn from_fov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let fx = f64::from(width) / 2.0 / (hfov_rad / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        }
    }
}

/// Depth noise `σ(z) = a + b (z − z₀)²` (m), the axial model of Nguyen, Izadi & Lovell
/// (3DIMPVT 2012) for structured-light sensors, plus independent per-pixel dropout.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DepthNoise {
    /// Constant term a (m).
    pub base_m: f64,
    /// Quadratic coefficient b (1/m).
    pub quadratic_per_m: f64,
    /// Depth of minimum noise z₀ (m).
    pub min_noise_depth_m: f64,
    /// Probability that a pixel returns nothing.
    pub dropout: f64,
}

impl DepthNoise {
    /// Nguyen et al.'s Kinect fit: `σ = 0.0012 + 0.0019 (z − 0.4)²`, 1 % dropout.
    pub const KINECT_LIKE: Self = Self {
        base_m: 0.0012,
        quadratic_per_m: 0.0019,
        min_noise_depth_m: 0.4,
        dropout: 0.01,
    };
    /// No noise, no dropout (for exact tests).
    pub const NONE: Self = Self {
        base_m: 0.0,
        quadratic_per_m: 0.0,
        min_noise_depth_m: 0.0,
        dropout: 0.0,
    };

    /// σ at depth z (m).
    pub fn sigma_m(&self, depth_m: f64) -> f64 {
        let d = depth_m - self.min_noise_depth_m;
        self.base_m + self.quadratic_per_m * d * d
    }
}

/// Points and their surface normals, sensor frame.
type Rendered = (Vec<Point3<f64>>, Vec<Vector3<f64>>);

/// A depth camera: intrinsics, valid depth range and noise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DepthCamera {
    /// Intrinsics.
    pub intrinsics: PinholeIntrinsics,
    /// Nearest valid depth (m).
    pub min_depth_m: f64,
    /// Farthest valid depth (m).
    pub max_depth_m: f64,
    /// Noise model.
    pub noise: DepthNoise,
}

impl Default for DepthCamera {
    /// 160×120 px, 60° horizontal field of view, 0.3–2.5 m, Kinect-like noise: about 1 cm pixel
    /// spacing at the task distance of 1.5 m.
    fn default() -> Self {
        Self {
            intrinsics: PinholeIntrinsics::from_fov(160, 120, 60f64.to_radians()),
            min_depth_m: 0.3,
            max_depth_m: 2.5,
            noise: DepthNoise::KINECT_LIKE,
        }
    }
}

impl DepthCamera {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), TwinError> {
        let i = &self.intrinsics;
        let bad = |name, value: f64, reason| {
            Err(TwinError::InvalidParameter {
                name,
                value,
                reason,
            })
        };
        if i.width == 0 || i.height == 0 {
            return bad(
                "image size",
                f64::from(i.width.min(i.height)),
                "must be at least 1 px",
            );
        }
        if !(i.fx > 0.0 && i.fy > 0.0 && i.fx.is_finite() && i.fy.is_finite()) {
            return bad("focal length", i.fx.min(i.fy), "must be positive");
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return bad("depth range", self.max_depth_m, "needs 0 ≤ min < max");
        }
        if !(0.0..1.0).contains(&self.noise.dropout) {
            return bad("dropout", self.noise.dropout, "must lie in [0, 1)");
        }
        Ok(())
    }

    /// Renders one frame from `world_from_sensor`: each pixel's ray is cast into `bvh`; a hit at
    /// depth z within range becomes a point `z·(x̃, ỹ, 1)` in the sensor frame (x̃, ỹ normalised
    /// image coordinates), with z perturbed by `N(0, σ(z)²)`. Seeded per image row, so the frame is
    /// identical for a seed whatever the thread count.
    pub fn capture(
        &self,
        bvh: &Bvh,
        world_from_sensor: &Isometry3<f64>,
        seed: u64,
    ) -> Result<PointCloud, TwinError> {
        let (points, _) = self.render(bvh, world_from_sensor, seed)?;
        Ok(PointCloud::new("sensor", points))
    }

    /// Like [`DepthCamera::capture`], with each point's true surface normal (the hit triangle's,
    /// in the sensor frame, flipped to face the sensor): what a virtual sensor in the twin sees.
    pub fn capture_with_normals(
        &self,
        bvh: &Bvh,
        world_from_sensor: &Isometry3<f64>,
        seed: u64,
    ) -> Result<PointCloud, TwinError> {
        let (points, normals) = self.render(bvh, world_from_sensor, seed)?;
        PointCloud::from_parts("sensor", points, Some(normals), None).map_err(|e| {
            TwinError::InvalidParameter {
                name: "render",
                value: 0.0,
                reason: if matches!(e, crate::cloud::CloudError::LengthMismatch { .. }) {
                    "normals and points differ"
                } else {
                    "invalid"
                },
            }
        })
    }

    fn render(
        &self,
        bvh: &Bvh,
        world_from_sensor: &Isometry3<f64>,
        seed: u64,
    ) -> Result<Rendered, TwinError> {
        self.validate()?;
        let i = self.intrinsics;
        let origin = Point3::from(world_from_sensor.translation.vector);
        let sensor_from_world = world_from_sensor.rotation.inverse();
        let rows: Vec<Vec<(Point3<f64>, Vector3<f64>)>> = (0..i.height)
            .into_par_iter()
            .map(|v| {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    seed ^ (u64::from(v) + 1).wrapping_mul(0xA24B_AED4_963E_E407),
                );
                let mut row = Vec::with_capacity(i.width as usize);
                for u in 0..i.width {
                    let ray_in_sensor = Vector3::new(
                        (f64::from(u) + 0.5 - i.cx) / i.fx,
                        (f64::from(v) + 0.5 - i.cy) / i.fy,
                        1.0,
                    );
                    let dir_unit = ray_in_sensor.normalize();
                    let dir_in_world = world_from_sensor.rotation * dir_unit;
                    let max_range = self.max_depth_m / dir_unit.z;
                    let dropped = rng.random::<f64>() < self.noise.dropout;
                    let gauss: f64 = StandardNormal.sample(&mut rng);
                    if dropped {
                        continue;
                    }
                    let Some(hit) = bvh.cast(&origin, &dir_in_world, max_range) else {
                        continue;
                    };
                    let depth = hit.distance_m * dir_unit.z;
                    if depth < self.min_depth_m || depth > self.max_depth_m {
                        continue;
                    }
                    let noisy = depth + gauss * self.noise.sigma_m(depth);
                    let n = sensor_from_world * hit.normal;
                    let n = if n.dot(&dir_unit) > 0.0 { -n } else { n };
                    row.push((Point3::from(ray_in_sensor * noisy), n));
                }
                row
            })
            .collect();
        Ok(rows.into_iter().flatten().unzip())
    }
}
