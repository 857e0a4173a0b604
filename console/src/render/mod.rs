//! The 3D view's renderer: points, lines and meshes on wgpu, drawn into an offscreen target with
//! depth and composited into egui. It knows nothing of the app, the panels or spirit's messages
//! (DESIGN §1): callers hand it [`SceneDrawData`] in world coordinates and a [`ViewFrame`].
//!
//! Long-lived GPU state (pipelines, buffers, targets) lives in [`Renderer3d`], which sits in
//! egui_wgpu's `CallbackResources`; per-frame draw data is shared behind an `Arc` with a
//! generation number, so a cloud is uploaded once, not every frame.

mod adapter;
mod camera;
mod draw_data;
mod egui_callback;
mod gpu;
mod pipelines;
mod readback;

pub use adapter::{BackendChoice, GpuErrors, PointPath, install_error_handler};
pub use camera::{CameraPreset, OrbitCamera, perspective_zero_to_one};
pub use draw_data::{LineVertex, MeshVertex, PointVertex, SceneDrawData, ViewFrame};
pub use egui_callback::{View3dCallback, install, install_with};
pub use gpu::Renderer3d;
pub use pipelines::OFFSCREEN_FORMAT;
pub use readback::{ReadbackError, texture_to_image};

/// The WGSL sources, for the CPU-only validation test and for pipeline creation.
pub mod shaders {
    /// Point sprites read from a storage buffer (adapters with vertex-stage storage).
    pub const POINTS: &str = concat!(
        include_str!("shaders/frame.wgsl"),
        include_str!("shaders/points.wgsl")
    );
    /// Point sprites from an instance buffer (GL/GLES and other adapters without it).
    pub const POINTS_INSTANCED: &str = concat!(
        include_str!("shaders/frame.wgsl"),
        include_str!("shaders/points_instanced.wgsl")
    );
    /// Line lists.
    pub const LINES: &str = concat!(
        include_str!("shaders/frame.wgsl"),
        include_str!("shaders/lines.wgsl")
    );
    /// Lit triangle meshes.
    pub const MESH: &str = concat!(
        include_str!("shaders/frame.wgsl"),
        include_str!("shaders/mesh.wgsl")
    );
    /// Offscreen target → egui pass.
    pub const COMPOSITE: &str = include_str!("shaders/composite.wgsl");
    /// All of them with their names.
    pub const ALL: [(&str, &str); 5] = [
        ("points.wgsl", POINTS),
        ("points_instanced.wgsl", POINTS_INSTANCED),
        ("lines.wgsl", LINES),
        ("mesh.wgsl", MESH),
        ("composite.wgsl", COMPOSITE),
    ];
}
