// Round point sprites sized in pixels, so a cloud reads the same at any distance: one triangle
// per point circumscribing the disc, the outside discarded. The points come from a storage
// buffer indexed by vertex_index / 3, in one non-instanced draw. Measured on Mesa's software
// rasteriser (lavapipe, 200k points, 1280×720; BENCHMARKS.md): instanced quads 6.4 frames/s,
// one draw of quads 16.9, one triangle per point 19.0, and without blending 25.7. Colours
// arrive in gamma space (like egui's) and are opaque.

// Matches `PointVertex`: position (world, m) and RGBA8 packed little-endian.
struct Point {
    x: f32,
    y: f32,
    z: f32,
    color: u32,
};

@group(1) @binding(0) var<storage, read> points: array<Point>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vertex: u32) -> VsOut {
    // One triangle per point that circumscribes the unit disc: half the triangles of a quad.
    var corners = array<vec2<f32>, 3>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(3.0, -1.0), vec2<f32>(-1.0, 3.0),
    );
    let p = points[vertex / 3u];
    let corner = corners[vertex % 3u];
    var clip = frame.clip_from_world * vec4<f32>(p.x, p.y, p.z, 1.0);
    // Offset in clip space by the radius in pixels: NDC spans 2 over the viewport.
    clip = vec4<f32>(clip.xy + corner * frame.point_radius_px * 2.0 / frame.viewport_px * clip.w, clip.zw);
    var out: VsOut;
    out.clip = clip;
    out.color = unpack4x8unorm(p.color);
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
