//! Out-of-distribution corruption of a measured cloud (paper §V-A).

use nalgebra::{Point3, Vector3};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::cloud::PointCloud;

/// The paper's stress test: a fraction of the points is displaced by one Gaussian whose mean has
/// a random direction and a norm up to `max_mean_m`, and whose standard deviation is drawn up to
/// `max_std_m` (paper: 0.25 m and 0.5 m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OodParams {
    /// Fraction of points perturbed, in [0, 1].
    pub fraction: f64,
    /// Largest mean displacement (m).
    pub max_mean_m: f64,
    /// Largest standard deviation (m).
    pub max_std_m: f64,
}

impl Default for OodParams {
    fn default() -> Self {
        Self {
            fraction: 0.5,
            max_mean_m: 0.25,
            max_std_m: 0.5,
        }
    }
}

/// Returns the corrupted cloud (normals, if any, are dropped: they no longer describe the
/// surface). Deterministic for a seed.
pub fn corrupt_ood(cloud: &PointCloud, params: &OodParams, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dir = Vector3::new(
        StandardNormal.sample(&mut rng),
        StandardNormal.sample(&mut rng),
        StandardNormal.sample(&mut rng),
    )
    .try_normalize(1e-12)
    .unwrap_or_else(Vector3::x);
    let mean = dir * rng.random_range(0.0..=params.max_mean_m.max(0.0));
    let std = rng.random_range(0.0..=params.max_std_m.max(0.0));
    displace_fraction(cloud, params.fraction, &mean, std, &mut rng)
}

/// `cloud` with a random `fraction` of its points (drawn from `rng`) each moved by
/// `mean + N(0, std²)` per axis; stamp and frame kept, normals dropped.
pub fn displace_fraction(
    cloud: &PointCloud,
    fraction: f64,
    mean: &Vector3<f64>,
    std: f64,
    rng: &mut ChaCha8Rng,
) -> PointCloud {
    let n = cloud.len();
    let k = ((fraction.clamp(0.0, 1.0) * n as f64).round() as usize).min(n);
    let mut points: Vec<Point3<f64>> = cloud.points().to_vec();
    for i in sample(rng, n, k) {
        let g = Vector3::new(
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
        );
        points[i] += mean + g * std.max(0.0);
    }
    PointCloud::new(cloud.frame_id(), points).with_stamp_ns(cloud.stamp_ns())
}
