// Triangle meshes (the twin, the robot's parts), flat colour with a headlight-free two-sided
// Lambert term so both faces of the twin's thin plates read.

struct MeshIn {
    @location(0) position_in_world: vec3<f32>,
    @location(1) normal_in_world: vec3<f32>,
    @location(2) color: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_main(vertex: MeshIn) -> VsOut {
    let light = normalize(vec3<f32>(0.4, 0.3, 0.85));
    let lambert = 0.45 + 0.55 * abs(dot(normalize(vertex.normal_in_world), light));
    var out: VsOut;
    out.clip = frame.clip_from_world * vec4<f32>(vertex.position_in_world, 1.0);
    out.color = vec4<f32>(vertex.color.rgb * lambert, vertex.color.a);
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return in.color;
}
