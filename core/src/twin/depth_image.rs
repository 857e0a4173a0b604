//! [`depth_image`]: a depth camera's cloud back onto its pixel grid, as an 8-bit image for
//! viewers (the XR headset's camera panel): near is bright, no return is black.

use nalgebra::Point3;

use super::PinholeIntrinsics;

/// Projects `points_in_sensor` (z forward, x right, y down, m) through `intrinsics` and keeps
/// the nearest point per pixel, mapped linearly from `min_depth_m` (255) to `max_depth_m` (1);
/// pixels without a point are 0. Row-major, `width × height` bytes.
pub fn depth_image(
    points_in_sensor: &[Point3<f64>],
    intrinsics: &PinholeIntrinsics,
    min_depth_m: f64,
    max_depth_m: f64,
) -> Vec<u8> {
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    let mut nearest = vec![f64::INFINITY; w * h];
    for p in points_in_sensor {
        if p.z.is_nan() || p.z <= 0.0 || !p.x.is_finite() || !p.y.is_finite() {
            continue;
        }
        let u = (intrinsics.fx * p.x / p.z + intrinsics.cx).floor();
        let v = (intrinsics.fy * p.y / p.z + intrinsics.cy).floor();
        if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
            continue;
        }
        let i = v as usize * w + u as usize;
        nearest[i] = nearest[i].min(p.z);
    }
    let span = (max_depth_m - min_depth_m).max(f64::EPSILON);
    nearest
        .iter()
        .map(|&z| {
            if z.is_finite() {
                let s = ((max_depth_m - z) / span).clamp(0.0, 1.0);
                (1.0 + 254.0 * s).round() as u8
            } else {
                0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plane_fills_the_image_at_its_depth_and_holes_stay_black() {
        let k = PinholeIntrinsics::from_fov(40, 30, 60f64.to_radians());
        // One point through every pixel centre of the left half, at z = 1.4 m.
        let mut points = Vec::new();
        for v in 0..30 {
            for u in 0..20 {
                let z = 1.4;
                points.push(Point3::new(
                    (f64::from(u) + 0.5 - k.cx) / k.fx * z,
                    (f64::from(v) + 0.5 - k.cy) / k.fy * z,
                    z,
                ));
            }
        }
        points.push(Point3::new(0.0, 0.0, -1.0)); // behind the camera: ignored
        let img = depth_image(&points, &k, 0.3, 2.5);
        let expected = (1.0 + 254.0 * (2.5 - 1.4) / 2.2f64).round() as u8;
        for v in 0..30 {
            for u in 0..40 {
                let px = img[v * 40 + u];
                assert_eq!(px, if u < 20 { expected } else { 0 }, "pixel ({u}, {v})");
            }
        }
    }
}
