//! Covariance glyphs of paper Fig. 5, in the world frame: the translation ellipsoid and one
//! rotation ellipse per axis.
//!
//! Σ is over `[δt; δω]` (DESIGN §2). The translation block `Σ_tt` is expressed in the frame the
//! estimate's translation lives in; `world_from_frame`'s rotation `R` turns it into the world:
//! `Σ_world = R Σ_tt Rᵀ`. The ellipsoid's semi-axes are `k √λ_i` along the eigenvectors `v_i` of
//! `Σ_world` (the k-σ surface `xᵀ Σ⁻¹ x = k²`).
//!
//! A small rotation `δω` moves the tip of the target's axis `e_i` (length `L`) by
//! `L δω × e_i = −L [e_i]ₓ δω`, whose covariance is `L² [e_i]ₓ Σ_ωω [e_i]ₓᵀ` (rank 2, in the
//! plane normal to `e_i`): its k-σ ellipse at the tip is the rotation glyph of axis i.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Why a covariance cannot be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GlyphError {
    /// A NaN or infinite entry.
    #[error("covariance has a non-finite entry")]
    NonFinite,
    /// An eigenvalue below zero beyond rounding: not a covariance.
    #[error("covariance is not positive semi-definite (eigenvalue {0:.3e})")]
    NotPositive(f64),
}

/// A k-σ ellipsoid: centre, unit axes (columns) and semi-axis lengths (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Ellipsoid {
    /// Centre (world, m).
    pub center_in_world: Point3<f64>,
    /// Unit principal axes in the world, one per column.
    pub axes: Matrix3<f64>,
    /// Semi-axis lengths `k √λ_i` (m), in the order of `axes`' columns.
    pub radii_m: Vector3<f64>,
}

impl Ellipsoid {
    /// `world_from_axes` as a rotation: eigenvectors may form a left-handed frame, so the third
    /// axis is flipped when they do (an ellipsoid is symmetric: it is the same glyph).
    pub fn rotation(&self) -> nalgebra::UnitQuaternion<f64> {
        let mut axes = self.axes;
        if axes.determinant() < 0.0 {
            axes.column_mut(2).neg_mut();
        }
        nalgebra::UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
            axes,
        ))
    }

    /// `segments` points of the principal ellipse spanned by axes `a` and `b` (0, 1, 2).
    pub fn principal_ring(&self, a: usize, b: usize, segments: usize) -> Vec<Point3<f64>> {
        let (ua, ub) = (
            self.axes.column(a) * self.radii_m[a],
            self.axes.column(b) * self.radii_m[b],
        );
        ring(&self.center_in_world, &ua, &ub, segments)
    }
}

/// Points on the ellipse `c + cos θ u + sin θ w`.
pub fn ring(
    center: &Point3<f64>,
    u: &Vector3<f64>,
    w: &Vector3<f64>,
    segments: usize,
) -> Vec<Point3<f64>> {
    let n = segments.max(3);
    (0..n)
        .map(|i| {
            let th = std::f64::consts::TAU * i as f64 / n as f64;
            center + u * th.cos() + w * th.sin()
        })
        .collect()
}

/// Eigen-decomposition of a symmetric 3×3 covariance, eigenvalues clamped at 0 after a
/// tolerance check (rounding can give −1e-20).
fn principal(cov: &Matrix3<f64>) -> Result<(Matrix3<f64>, Vector3<f64>), GlyphError> {
    if cov.iter().any(|v| !v.is_finite()) {
        return Err(GlyphError::NonFinite);
    }
    let sym = (cov + cov.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let scale = eig.eigenvalues.abs().max().max(f64::MIN_POSITIVE);
    if let Some(&bad) = eig.eigenvalues.iter().find(|&&l| l < -1e-9 * scale) {
        return Err(GlyphError::NotPositive(bad));
    }
    Ok((eig.eigenvectors, eig.eigenvalues.map(|l| l.max(0.0))))
}

/// The k-σ translation ellipsoid of `sigma_tt` (in a frame rotated by `world_from_frame`)
/// centred at `center_in_world`.
pub fn translation_ellipsoid(
    sigma_tt: &Matrix3<f64>,
    world_from_frame: &Matrix3<f64>,
    center_in_world: Point3<f64>,
    k: f64,
) -> Result<Ellipsoid, GlyphError> {
    let world = world_from_frame * sigma_tt * world_from_frame.transpose();
    let (axes, lambda) = principal(&world)?;
    Ok(Ellipsoid {
        center_in_world,
        axes,
        radii_m: lambda.map(|l| k * l.sqrt()),
    })
}

/// The covariance of the tip displacement of unit axis `e` (world) of length `length_m` under a
/// rotation error with covariance `sigma_ww_world` (world axes): `L² [e]ₓ Σ_ωω [e]ₓᵀ`.
pub fn axis_tip_covariance(
    sigma_ww_world: &Matrix3<f64>,
    e: &Vector3<f64>,
    length_m: f64,
) -> Matrix3<f64> {
    let ex = e.cross_matrix();
    ex * sigma_ww_world * ex.transpose() * (length_m * length_m)
}

/// The k-σ rotation ellipse of each axis of a frame at `origin_in_world` with world axes
/// `world_from_frame` (columns), drawn at the axis tips (length `length_m`). `sigma_ww` is in
/// the frame's own axes and turned into the world like the translation block.
pub fn rotation_ellipses(
    sigma_ww: &Matrix3<f64>,
    world_from_frame: &Matrix3<f64>,
    origin_in_world: &Point3<f64>,
    length_m: f64,
    k: f64,
) -> Result<[Ellipsoid; 3], GlyphError> {
    let world = world_from_frame * sigma_ww * world_from_frame.transpose();
    let mut out = Vec::with_capacity(3);
    for i in 0..3 {
        let e: Vector3<f64> = world_from_frame.column(i).into();
        let tip = origin_in_world + e * length_m;
        let (axes, lambda) = principal(&axis_tip_covariance(&world, &e, length_m))?;
        out.push(Ellipsoid {
            center_in_world: tip,
            axes,
            radii_m: lambda.map(|l| k * l.sqrt()),
        });
    }
    let [a, b, c]: [Ellipsoid; 3] = out.try_into().map_err(|_| GlyphError::NonFinite)?;
    Ok([a, b, c])
}

/// The glyphs of paper Fig. 5 for an estimate's 6×6 Σ (`[δt; δω]`, DESIGN §2): the k-σ
/// translation ellipsoid of `Σ_tt` (in the perceived partition's axes `world_from_partition`)
/// centred at the fixture target, and the rotation ellipses of `Σ_ωω` at the tips of the
/// target's axes (length `axis_m`). The console and the XR bridge draw exactly these.
pub fn estimate_glyphs(
    covariance: &nalgebra::Matrix6<f64>,
    world_from_partition: &nalgebra::Isometry3<f64>,
    fixture_target: &nalgebra::Isometry3<f64>,
    axis_m: f64,
    k: f64,
) -> Result<(Ellipsoid, [Ellipsoid; 3]), GlyphError> {
    let sigma_tt: Matrix3<f64> = covariance.fixed_view::<3, 3>(0, 0).into_owned();
    let sigma_ww: Matrix3<f64> = covariance.fixed_view::<3, 3>(3, 3).into_owned();
    let origin = Point3::from(fixture_target.translation.vector);
    let partition_axes = world_from_partition
        .rotation
        .to_rotation_matrix()
        .into_inner();
    let target_axes = fixture_target.rotation.to_rotation_matrix().into_inner();
    Ok((
        translation_ellipsoid(&sigma_tt, &partition_axes, origin, k)?,
        rotation_ellipses(&sigma_ww, &target_axes, &origin, axis_m, k)?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;

    #[test]
    fn ellipsoid_of_a_diagonal_covariance_has_k_sigma_radii() {
        let s = Matrix3::from_diagonal(&Vector3::new(0.01, 0.04, 0.0025));
        let e =
            translation_ellipsoid(&s, &Matrix3::identity(), Point3::origin(), 2.0).expect("valid");
        let mut r: Vec<f64> = e.radii_m.iter().copied().collect();
        r.sort_by(f64::total_cmp);
        assert_relative_eq!(r[0], 0.1, epsilon = 1e-12);
        assert_relative_eq!(r[1], 0.2, epsilon = 1e-12);
        assert_relative_eq!(r[2], 0.4, epsilon = 1e-12);
    }

    #[test]
    fn ring_points_lie_on_the_k_sigma_surface_after_rotation() {
        // A full covariance, rotated into the world: every ring point x satisfies
        // (x − c)ᵀ Σ_world⁻¹ (x − c) = k², checked with an explicit solve (independent of the
        // eigen path).
        let s = Matrix3::new(0.02, 0.005, 0.001, 0.005, 0.01, 0.002, 0.001, 0.002, 0.03);
        let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        let c = Point3::new(1.0, 2.0, 3.0);
        let e = translation_ellipsoid(&s, &r, c, 2.0).expect("valid");
        let world = r * s * r.transpose();
        let chol = world.cholesky().expect("pd");
        for (a, b) in [(0, 1), (1, 2), (0, 2)] {
            for p in e.principal_ring(a, b, 16) {
                let d = p - c;
                assert_relative_eq!(d.dot(&chol.solve(&d)), 4.0, epsilon = 1e-9);
            }
        }
    }

    #[test]
    fn rotation_about_z_moves_the_x_tip_along_y() {
        // Only yaw uncertainty (σ = 0.1 rad): the x axis tip (L = 0.5) moves ±k·L·σ along y and
        // not at all along x or z; the z tip does not move.
        let s = Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, 0.01));
        let [ex, _ey, ez] =
            rotation_ellipses(&s, &Matrix3::identity(), &Point3::origin(), 0.5, 2.0)
                .expect("valid");
        let largest = |e: &Ellipsoid| e.radii_m.max();
        assert_relative_eq!(largest(&ex), 2.0 * 0.5 * 0.1, epsilon = 1e-12);
        let i = ex.radii_m.imax();
        assert_relative_eq!(ex.axes.column(i).y.abs(), 1.0, epsilon = 1e-12);
        assert_relative_eq!(largest(&ez), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn bad_covariances_are_refused() {
        let mut s = Matrix3::identity();
        s[(1, 1)] = -0.5;
        assert!(matches!(
            translation_ellipsoid(&s, &Matrix3::identity(), Point3::origin(), 2.0),
            Err(GlyphError::NotPositive(_))
        ));
        s[(1, 1)] = f64::NAN;
        assert_eq!(
            translation_ellipsoid(&s, &Matrix3::identity(), Point3::origin(), 2.0),
            Err(GlyphError::NonFinite)
        );
    }
}
