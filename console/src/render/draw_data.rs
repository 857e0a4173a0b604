//! What one frame of the 3D view draws, in world coordinates, as the GPU reads it.

use bytemuck::{Pod, Zeroable};
use nalgebra::Matrix4;

/// One point: position (world, m) and colour (sRGB, gamma space, RGBA8). 16 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct PointVertex {
    /// Position in the world (m).
    pub position_in_world: [f32; 3],
    /// RGBA8, gamma space.
    pub color: [u8; 4],
}

/// One end of a line segment (the line list pairs consecutive vertices).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct LineVertex {
    /// Position in the world (m).
    pub position_in_world: [f32; 3],
    /// RGBA8, gamma space.
    pub color: [u8; 4],
}

/// One corner of a triangle (the triangle list takes consecutive triples).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct MeshVertex {
    /// Position in the world (m).
    pub position_in_world: [f32; 3],
    /// Face normal in the world (unit).
    pub normal_in_world: [f32; 3],
    /// RGBA8, gamma space.
    pub color: [u8; 4],
}

/// Everything the view draws; rebuilt by the app when its content changes.
#[derive(Debug, Clone, Default)]
pub struct SceneDrawData {
    /// Point sprites.
    pub points: Vec<PointVertex>,
    /// Line list (even length).
    pub lines: Vec<LineVertex>,
    /// Triangle list (length a multiple of 3).
    pub triangles: Vec<MeshVertex>,
}

impl SceneDrawData {
    /// Appends a segment.
    pub fn line(&mut self, a: [f32; 3], b: [f32; 3], color: [u8; 4]) {
        self.lines.push(LineVertex {
            position_in_world: a,
            color,
        });
        self.lines.push(LineVertex {
            position_in_world: b,
            color,
        });
    }

    /// Appends a closed polyline.
    pub fn line_loop(&mut self, points: &[[f32; 3]], color: [u8; 4]) {
        for (i, a) in points.iter().enumerate() {
            let b = points[(i + 1) % points.len()];
            self.line(*a, b, color);
        }
    }
}

/// Per-frame view parameters: camera and viewport.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewFrame {
    /// `clip_from_world`, depth in [0, 1].
    pub clip_from_world: Matrix4<f32>,
    /// Viewport in physical pixels (width, height), each ≥ 1.
    pub size_px: [u32; 2],
    /// Point sprite radius (physical pixels).
    pub point_radius_px: f32,
}

/// The uniform block all shaders share (`struct Frame` in the WGSL files).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct FrameUniform {
    pub clip_from_world: [[f32; 4]; 4],
    pub viewport_px: [f32; 2],
    pub point_radius_px: f32,
    pub pad: f32,
}

impl From<&ViewFrame> for FrameUniform {
    fn from(f: &ViewFrame) -> Self {
        let m = f.clip_from_world;
        // WGSL mat4x4 is column-major, as nalgebra stores it.
        let mut cols = [[0.0; 4]; 4];
        for (c, col) in cols.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate() {
                *v = m[(r, c)];
            }
        }
        Self {
            clip_from_world: cols,
            viewport_px: [f.size_px[0].max(1) as f32, f.size_px[1].max(1) as f32],
            point_radius_px: f.point_radius_px,
            pad: 0.0,
        }
    }
}
