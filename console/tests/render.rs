//! The 3D renderer against closed-form expectations, read back from the GPU: a point projects
//! where the camera matrix says, depth hides what is behind, the clear colour fills the rest.

use eframe::egui_wgpu::wgpu;
use nalgebra::{Point3, Vector4};
use spirit_console::headless::{AdapterPreference, render_state_on};
use spirit_console::render::{
    BackendChoice, CameraPreset, LineVertex, OrbitCamera, PointPath, PointVertex, Renderer3d,
    SceneDrawData, ViewFrame, texture_to_image,
};

const RED: [u8; 4] = [255, 0, 0, 255];
const GREEN: [u8; 4] = [0, 255, 0, 255];
const BACKGROUND: [u8; 4] = [10, 20, 30, 255];

fn draw(
    layers: &[(u64, &SceneDrawData)],
    camera: &OrbitCamera,
    size: [u32; 2],
) -> image::RgbaImage {
    draw_with(layers, camera, size, BackendChoice::Auto, None)
}

/// Draws on `backend` with the point path the device allows, or `path`.
fn draw_with(
    layers: &[(u64, &SceneDrawData)],
    camera: &OrbitCamera,
    size: [u32; 2],
    backend: BackendChoice,
    path: Option<PointPath>,
) -> image::RgbaImage {
    let state = render_state_on(AdapterPreference::Cpu, backend).expect("adapter");
    let path = path.unwrap_or_else(|| PointPath::for_device(&state.adapter, &state.device));
    let mut r = Renderer3d::new(&state.device, state.target_format, path);
    assert_eq!(r.point_path(), path);
    let frame = ViewFrame {
        clip_from_world: camera.clip_from_world(f64::from(size[0]) / f64::from(size[1])),
        size_px: size,
        point_radius_px: 4.0,
    };
    let mut encoder = state
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    r.render_offscreen(
        &state.device,
        &state.queue,
        &mut encoder,
        1,
        layers,
        &frame,
        BACKGROUND,
    );
    state.queue.submit([encoder.finish()]);
    let texture = r.view_texture(1).expect("rendered");
    texture_to_image(&state.device, &state.queue, texture).expect("readback")
}

/// Pixel of a world point through the same matrix the renderer uses (NDC → pixel, y down).
fn pixel_of(camera: &OrbitCamera, p: Point3<f64>, size: [u32; 2]) -> (u32, u32) {
    let m = camera.clip_from_world(f64::from(size[0]) / f64::from(size[1]));
    let c = m * Vector4::new(p.x as f32, p.y as f32, p.z as f32, 1.0);
    let (x, y) = (c.x / c.w, c.y / c.w);
    (
        ((x * 0.5 + 0.5) * size[0] as f32) as u32,
        ((0.5 - y * 0.5) * size[1] as f32) as u32,
    )
}

fn point(p: Point3<f64>, color: [u8; 4]) -> PointVertex {
    PointVertex {
        position_in_world: [p.x as f32, p.y as f32, p.z as f32],
        color,
    }
}

#[test]
fn a_point_lands_on_its_projected_pixel_and_depth_hides_the_far_one() {
    let size = [320, 200];
    let camera = OrbitCamera::preset(CameraPreset::Side, Point3::new(0.0, 0.0, 1.0), None);
    let near = Point3::new(0.3, 0.0, 1.1);
    // A red point straight behind the green one along the view ray, drawn *after* it.
    let eye = camera.eye_in_world();
    let far = eye + (near - eye) * 1.5;
    let mut data = SceneDrawData::default();
    data.points.push(point(near, GREEN));
    data.points.push(point(far, RED));
    let lone = Point3::new(-0.4, 0.0, 0.8);
    data.points.push(point(lone, RED));
    let img = draw(&[(1, &data)], &camera, size);
    let (x, y) = pixel_of(&camera, near, size);
    assert_eq!(
        img.get_pixel(x, y).0,
        GREEN,
        "near point at its pixel, in front"
    );
    let (x, y) = pixel_of(&camera, lone, size);
    assert_eq!(img.get_pixel(x, y).0, RED, "lone point at its pixel");
    assert_eq!(img.get_pixel(2, 2).0, BACKGROUND);
    assert_eq!(img.get_pixel(size[0] - 3, size[1] - 3).0, BACKGROUND);
}

#[test]
fn a_line_passes_through_its_projected_pixel_one_pixel_wide() {
    let size = [200, 200];
    let camera = OrbitCamera::preset(CameraPreset::Top, Point3::new(0.0, 0.0, 0.0), None);
    let mut lines = SceneDrawData::default();
    lines.lines.push(LineVertex {
        position_in_world: [-1.0, 0.0, 0.0],
        color: GREEN,
    });
    lines.lines.push(LineVertex {
        position_in_world: [1.0, 0.0, 0.0],
        color: GREEN,
    });
    let empty = SceneDrawData::default();
    let img = draw(&[(1, &empty), (1, &lines)], &camera, size);
    let (x, y) = pixel_of(&camera, Point3::new(0.5, 0.0, 0.0), size);
    let hit = (y.saturating_sub(1)..=y + 1)
        .flat_map(|yy| (x.saturating_sub(1)..=x + 1).map(move |xx| (xx, yy)))
        .any(|(xx, yy)| img.get_pixel(xx, yy).0 == GREEN);
    assert!(hit, "the line crosses its projected pixel");
    let green = img.pixels().filter(|p| p.0 == GREEN).count();
    assert!(
        (50..2000).contains(&green),
        "a 1-px line, not a fill: {green}"
    );
}

fn three_points() -> (OrbitCamera, SceneDrawData) {
    let camera = OrbitCamera::preset(CameraPreset::Side, Point3::new(0.0, 0.0, 1.0), None);
    let mut data = SceneDrawData::default();
    for (i, c) in [RED, GREEN, [0, 0, 255, 255]].into_iter().enumerate() {
        data.points
            .push(point(Point3::new(-0.3 + 0.3 * i as f64, 0.0, 1.0), c));
    }
    (camera, data)
}

#[test]
fn the_instance_buffer_path_draws_the_same_picture_as_the_storage_path() {
    let size = [160, 100];
    let (camera, data) = three_points();
    let storage = draw_with(
        &[(1, &data)],
        &camera,
        size,
        BackendChoice::Vulkan,
        Some(PointPath::StorageBuffer),
    );
    let instanced = draw_with(
        &[(1, &data)],
        &camera,
        size,
        BackendChoice::Vulkan,
        Some(PointPath::InstanceBuffer),
    );
    let differing = storage
        .pixels()
        .zip(instanced.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        differing, 0,
        "pixels that differ between the two point paths"
    );
    let lit = storage.pixels().filter(|p| p.0 != BACKGROUND).count();
    assert!(lit > 30, "three 4-px discs drawn: {lit} pixels");
}

#[test]
fn the_gl_backend_chooses_the_instance_path_and_draws_the_points() {
    // llvmpipe through wgpu's GL backend: no vertex-stage storage buffers (the panic of issue
    // #14). The device's own limits choose the path; the points land where they project.
    let state = render_state_on(AdapterPreference::Cpu, BackendChoice::Gl).expect("a GL adapter");
    assert_eq!(state.adapter.get_info().backend, wgpu::Backend::Gl);
    assert_eq!(
        PointPath::for_device(&state.adapter, &state.device),
        PointPath::InstanceBuffer
    );
    drop(state);
    let size = [160, 100];
    let (camera, data) = three_points();
    let img = draw_with(&[(1, &data)], &camera, size, BackendChoice::Gl, None);
    for p in &data.points {
        let q = Point3::new(
            f64::from(p.position_in_world[0]),
            f64::from(p.position_in_world[1]),
            f64::from(p.position_in_world[2]),
        );
        let (x, y) = pixel_of(&camera, q, size);
        assert_eq!(img.get_pixel(x, y).0, p.color, "point at its pixel on GL");
    }
}
