//! Every WGSL shader parses and validates with naga on the CPU (no adapter needed).

#[test]
fn shaders_validate() {
    let shaders = spirit_console::render::shaders::ALL;
    assert_eq!(shaders.len(), 5);
    for (name, source) in shaders {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        let entry: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        assert_eq!(entry, ["vs_main", "fs_main"], "{name}");
    }
}

#[test]
fn a_broken_shader_is_caught() {
    // The test above can fail: a type error is reported by the validator.
    let broken = "@fragment fn fs_main() -> @location(0) vec4<f32> { return vec3<f32>(1.0); }";
    let parsed = naga::front::wgsl::parse_str(broken);
    let invalid = match parsed {
        Err(_) => true,
        Ok(m) => naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&m)
        .is_err(),
    };
    assert!(invalid);
}
