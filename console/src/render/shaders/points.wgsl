// Point sprites: one instance per point, six vertices (two triangles) per instance, sized in
// pixels so a cloud reads the same at any distance. Colours arrive in gamma space (like egui's).

struct Frame {
    clip_from_world: mat4x4<f32>,
    viewport_px: vec2<f32>,
    point_radius_px: f32,
    _pad: f32,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct PointIn {
    @location(0) position_in_world: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vertex: u32, point: PointIn) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(-1.0, 1.0),
        vec2<f32>(-1.0, 1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
    );
    let corner = corners[vertex % 6u];
    var clip = frame.clip_from_world * vec4<f32>(point.position_in_world, 1.0);
    // Offset in clip space by the radius in pixels: NDC spans 2 over the viewport.
    clip = vec4<f32>(clip.xy + corner * frame.point_radius_px * 2.0 / frame.viewport_px * clip.w, clip.zw);
    var out: VsOut;
    out.clip = clip;
    out.color = point.color;
    out.corner = corner;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    // Round points: discard the quad's corners.
    if dot(in.corner, in.corner) > 1.0 {
        discard;
    }
    return in.color;
}
