// The same round point sprites as points.wgsl, for adapters without storage buffers in the
// vertex stage (GL/GLES, WebGL2-class): the point is a per-instance vertex attribute and the
// three corners of its triangle come from vertex_index, drawn as `draw(0..3, 0..n)`. Same
// picture, same fragment stage.

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_main(
    @builtin(vertex_index) vertex: u32,
    @location(0) position: vec3<f32>,
    @location(1) color: vec4<f32>,
) -> VsOut {
    var corners = array<vec2<f32>, 3>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(3.0, -1.0), vec2<f32>(-1.0, 3.0),
    );
    let corner = corners[vertex % 3u];
    var clip = frame.clip_from_world * vec4<f32>(position, 1.0);
    clip = vec4<f32>(clip.xy + corner * frame.point_radius_px * 2.0 / frame.viewport_px * clip.w, clip.zw);
    var out: VsOut;
    out.clip = clip;
    out.color = color;
    out.corner = corner;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    if dot(in.corner, in.corner) > 1.0 {
        discard;
    }
    return in.color;
}
