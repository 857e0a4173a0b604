//! Lit triangle meshes (`mesh.wgsl`): the twin, position + normal + colour per vertex.

use eframe::egui_wgpu::wgpu;

use super::{pipeline_layout, scene_pipeline};
use crate::render::draw_data::MeshVertex;
use crate::render::shaders;

/// The mesh pipeline; `frame_layout` is group 0.
pub fn mesh_pipeline(
    device: &wgpu::Device,
    frame_layout: &wgpu::BindGroupLayout,
) -> wgpu::RenderPipeline {
    let layout = pipeline_layout(device, &[Some(frame_layout)]);
    let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4];
    scene_pipeline(
        device,
        "view3d mesh",
        shaders::MESH,
        &layout,
        &[Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<MeshVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })],
        wgpu::PrimitiveTopology::TriangleList,
    )
}
