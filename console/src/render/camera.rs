//! [`OrbitCamera`]: the 3D view's camera — orbit about a target, pan, zoom — and its projection.
//!
//! World frame is the twin's (z up, DESIGN §2). The camera looks at `target_in_world` from
//! `distance_m` away, at `yaw_rad` about world z (0 looks along +x) and `pitch_rad` above the
//! horizon. The projection maps depth to wgpu's [0, 1] clip range (not OpenGL's [−1, 1]).

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};

/// The camera presets of the view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum CameraPreset {
    /// From behind and above the robot's depth camera toward the task.
    Robot,
    /// Straight down.
    Top,
    /// From the side, level.
    Side,
}

impl CameraPreset {
    /// All presets, in menu order.
    pub const ALL: [Self; 3] = [Self::Robot, Self::Top, Self::Side];

    /// The name shown on its button.
    pub fn label(self) -> &'static str {
        match self {
            Self::Robot => "robot",
            Self::Top => "top",
            Self::Side => "side",
        }
    }
}

/// An orbit camera.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OrbitCamera {
    /// The point the camera orbits and looks at (world, m).
    pub target_in_world: Point3<f64>,
    /// Distance from the target (m).
    pub distance_m: f64,
    /// Azimuth about world z (rad); 0 looks along +x.
    pub yaw_rad: f64,
    /// Elevation of the eye above the target's horizon (rad), within ±89°: positive looks down.
    pub pitch_rad: f64,
    /// Vertical field of view (rad).
    pub fov_y_rad: f64,
}

/// Zoom limits (m).
const MIN_DISTANCE_M: f64 = 0.2;
const MAX_DISTANCE_M: f64 = 50.0;
/// How far from the world origin a restored camera target may be (m).
const MAX_TARGET_COORDINATE_M: f64 = 1.0e4;
/// Vertical fields of view a restored camera may have (rad): 10°–120°.
const FOV_Y_RANGE_RAD: (f64, f64) = (
    10.0 * std::f64::consts::PI / 180.0,
    120.0 * std::f64::consts::PI / 180.0,
);
/// Elevation limit: the view never flips over the pole.
const MAX_PITCH_RAD: f64 = 89.0 * std::f64::consts::PI / 180.0;

impl OrbitCamera {
    /// The camera of a preset, looking at `target_in_world`; `world_from_sensor` orients the
    /// robot preset behind the robot's own camera.
    pub fn preset(
        preset: CameraPreset,
        target_in_world: Point3<f64>,
        world_from_sensor: Option<&Isometry3<f64>>,
    ) -> Self {
        let (yaw_rad, pitch_rad, distance_m) = match preset {
            CameraPreset::Robot => {
                // Sensor optical axis is +z of the sensor frame (pinhole convention).
                let yaw = world_from_sensor.map_or(0.6, |w| {
                    let axis = w.rotation * Vector3::z();
                    axis.y.atan2(axis.x)
                });
                (yaw, 25f64.to_radians(), 3.5)
            }
            CameraPreset::Top => (0.0, MAX_PITCH_RAD, 6.0),
            CameraPreset::Side => (std::f64::consts::FRAC_PI_2, 0.0, 5.0),
        };
        Self {
            target_in_world,
            distance_m,
            yaw_rad,
            pitch_rad,
            fov_y_rad: 50f64.to_radians(),
        }
    }

    /// The camera centre in the world (m).
    pub fn eye_in_world(&self) -> Point3<f64> {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        // The view direction: along +x at yaw 0, tilted down by the pitch (the eye sits above the
        // target for a positive pitch).
        self.target_in_world - Vector3::new(cy * cp, sy * cp, -sp) * self.distance_m
    }

    /// Rotates by a drag of (dx, dy) radians.
    pub fn orbit(&mut self, d_yaw_rad: f64, d_pitch_rad: f64) {
        self.yaw_rad = (self.yaw_rad + d_yaw_rad).rem_euclid(std::f64::consts::TAU);
        self.pitch_rad = (self.pitch_rad + d_pitch_rad).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
    }

    /// This camera with every field brought into what the controls can produce (a persisted
    /// camera may come from another version or a hand edit): a non-finite field takes `fallback`'s
    /// value, a finite one is clamped. Returns the names of the fields changed.
    #[must_use]
    pub fn sanitized(mut self, fallback: &Self) -> (Self, Vec<&'static str>) {
        let mut changed = Vec::new();
        let mut fix = |name: &'static str, v: &mut f64, fallback: f64, lo: f64, hi: f64| {
            let fixed = if v.is_finite() {
                v.clamp(lo, hi)
            } else {
                fallback
            };
            if fixed.to_bits() != v.to_bits() {
                *v = fixed;
                changed.push(name);
            }
        };
        let far = MAX_TARGET_COORDINATE_M;
        for (i, name) in ["target x", "target y", "target z"].into_iter().enumerate() {
            fix(
                name,
                &mut self.target_in_world[i],
                fallback.target_in_world[i],
                -far,
                far,
            );
        }
        fix(
            "distance",
            &mut self.distance_m,
            fallback.distance_m,
            MIN_DISTANCE_M,
            MAX_DISTANCE_M,
        );
        let tau = std::f64::consts::TAU;
        fix("yaw", &mut self.yaw_rad, fallback.yaw_rad, -tau, tau);
        fix(
            "pitch",
            &mut self.pitch_rad,
            fallback.pitch_rad,
            -MAX_PITCH_RAD,
            MAX_PITCH_RAD,
        );
        let (lo, hi) = FOV_Y_RANGE_RAD;
        fix(
            "field of view",
            &mut self.fov_y_rad,
            fallback.fov_y_rad,
            lo,
            hi,
        );
        (self, changed)
    }

    /// Moves the target in the view plane by (right, up) metres.
    pub fn pan(&mut self, right_m: f64, up_m: f64) {
        let view_from_world = self.view_from_world();
        let world_from_view = view_from_world.inverse();
        // View axes: +x right, +y up, −z forward.
        let right = world_from_view.rotation * Vector3::x();
        let up = world_from_view.rotation * Vector3::y();
        self.target_in_world += right * right_m + up * up_m;
    }

    /// Zooms by a factor (< 1 moves closer), bounded to 0.2–50 m.
    pub fn zoom(&mut self, factor: f64) {
        if factor.is_finite() && factor > 0.0 {
            self.distance_m = (self.distance_m * factor).clamp(MIN_DISTANCE_M, MAX_DISTANCE_M);
        }
    }

    /// `view_from_world`: view axes x right, y up, looking along −z (right-handed).
    pub fn view_from_world(&self) -> Isometry3<f64> {
        let eye = self.eye_in_world();
        let up = if self.pitch_rad.abs() >= MAX_PITCH_RAD - 1e-9 {
            // Looking straight down: "up" on screen is the yaw direction.
            let (sy, cy) = self.yaw_rad.sin_cos();
            Vector3::new(cy, sy, 0.0)
        } else {
            Vector3::z()
        };
        Isometry3::look_at_rh(&eye, &self.target_in_world, &up)
    }

    /// `clip_from_world` for a viewport of `aspect` = width / height, depth in [0, 1].
    pub fn clip_from_world(&self, aspect: f64) -> Matrix4<f32> {
        let near = 0.02_f64.max(self.distance_m * 0.005);
        let far = self.distance_m * 20.0 + 50.0;
        let clip_from_view = perspective_zero_to_one(self.fov_y_rad, aspect.max(1e-3), near, far);
        (clip_from_view * self.view_from_world().to_homogeneous()).cast::<f32>()
    }
}

/// A right-handed perspective projection with depth mapped to [0, 1] (wgpu, Vulkan, D3D).
pub fn perspective_zero_to_one(fov_y_rad: f64, aspect: f64, near: f64, far: f64) -> Matrix4<f64> {
    let f = 1.0 / (fov_y_rad * 0.5).tan();
    let a = far / (near - far);
    Matrix4::new(
        f / aspect,
        0.0,
        0.0,
        0.0,
        0.0,
        f,
        0.0,
        0.0,
        0.0,
        0.0,
        a,
        a * near,
        0.0,
        0.0,
        -1.0,
        0.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector4;

    #[test]
    fn near_and_far_planes_map_to_zero_and_one() {
        let p = perspective_zero_to_one(1.0, 1.5, 0.1, 100.0);
        let near = p * Vector4::new(0.0, 0.0, -0.1, 1.0);
        let far = p * Vector4::new(0.0, 0.0, -100.0, 1.0);
        assert_relative_eq!(near.z / near.w, 0.0, epsilon = 1e-12);
        assert_relative_eq!(far.z / far.w, 1.0, epsilon = 1e-12);
    }

    #[test]
    fn the_target_projects_to_the_centre_of_the_view() {
        for preset in CameraPreset::ALL {
            let camera = OrbitCamera::preset(preset, Point3::new(1.0, -2.0, 0.5), None);
            let clip = camera.clip_from_world(16.0 / 9.0) * Vector4::new(1.0, -2.0, 0.5, 1.0);
            assert!(clip.w > 0.0, "{preset:?}: target behind the camera");
            assert!((clip.x / clip.w).abs() < 1e-5 && (clip.y / clip.w).abs() < 1e-5);
            let eye = camera.eye_in_world();
            assert_relative_eq!(
                (eye - camera.target_in_world).norm(),
                camera.distance_m,
                epsilon = 1e-9
            );
        }
    }

    #[test]
    fn orbit_keeps_distance_and_clamps_pitch() {
        let mut camera = OrbitCamera::preset(CameraPreset::Side, Point3::origin(), None);
        camera.orbit(0.3, 10.0);
        assert!(camera.pitch_rad <= MAX_PITCH_RAD);
        camera.pan(1.0, 0.0);
        let moved = camera.target_in_world;
        assert_relative_eq!(moved.coords.norm(), 1.0, epsilon = 1e-9);
        camera.zoom(0.0);
        assert!(camera.distance_m > 0.0);
    }
}
