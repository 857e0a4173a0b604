// Copies the 3D view's offscreen colour target into egui's render pass. egui sets the viewport
// to the callback's rectangle, so one full-screen triangle covers exactly the view.

@group(0) @binding(0) var view_color: texture_2d<f32>;
@group(0) @binding(1) var view_sampler: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vertex: u32) -> VsOut {
    let uv = vec2<f32>(f32((vertex << 1u) & 2u), f32(vertex & 2u));
    var out: VsOut;
    out.clip = vec4<f32>(uv * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0), 0.0, 1.0);
    out.uv = uv;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return textureSample(view_color, view_sampler, in.uv);
}
