// Lines (grid, axes, covariance ellipses) as a line list, one pixel wide.

struct Frame {
    clip_from_world: mat4x4<f32>,
    viewport_px: vec2<f32>,
    point_radius_px: f32,
    _pad: f32,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct LineIn {
    @location(0) position_in_world: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_main(vertex: LineIn) -> VsOut {
    var out: VsOut;
    out.clip = frame.clip_from_world * vec4<f32>(vertex.position_in_world, 1.0);
    out.color = vertex.color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return in.color;
}
