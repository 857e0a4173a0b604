// The uniform block every 3D shader shares (`FrameUniform` in draw_data.rs). Prepended to each
// shader source by `render::shaders` (WGSL has no include).

struct Frame {
    clip_from_world: mat4x4<f32>,
    viewport_px: vec2<f32>,
    point_radius_px: f32,
    _pad: f32,
};

@group(0) @binding(0) var<uniform> frame: Frame;
