//! Point sprites: from a storage buffer (`points.wgsl`, the fastest on lavapipe) where the device
//! has vertex-stage storage buffers, from an instance buffer (`points_instanced.wgsl`) elsewhere.
//! Both draw six vertices per point and give the same picture.

use eframe::egui_wgpu::wgpu;

use super::{pipeline_layout, scene_pipeline};
use crate::render::adapter::PointPath;
use crate::render::draw_data::PointVertex;
use crate::render::shaders;

// points.wgsl reads `PointVertex` as four 32-bit words.
const _: () = assert!(size_of::<PointVertex>() == 16);

/// The point pipeline of one path, with the storage path's bind group layout (`None` on the
/// instance path: creating it is what fails on adapters without vertex-stage storage buffers).
pub struct PointsPipeline {
    /// The pipeline.
    pub pipeline: wgpu::RenderPipeline,
    /// Group 1 of the storage path: the points as a read-only storage buffer.
    pub points_layout: Option<wgpu::BindGroupLayout>,
}

impl PointsPipeline {
    /// Creates the pipeline of `path` on `device`; `frame_layout` is group 0.
    pub fn new(
        device: &wgpu::Device,
        path: PointPath,
        frame_layout: &wgpu::BindGroupLayout,
    ) -> Self {
        match path {
            PointPath::StorageBuffer => {
                let points_layout =
                    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                        label: Some("view3d points"),
                        entries: &[wgpu::BindGroupLayoutEntry {
                            binding: 0,
                            visibility: wgpu::ShaderStages::VERTEX,
                            ty: wgpu::BindingType::Buffer {
                                ty: wgpu::BufferBindingType::Storage { read_only: true },
                                has_dynamic_offset: false,
                                min_binding_size: None,
                            },
                            count: None,
                        }],
                    });
                let layout = pipeline_layout(device, &[Some(frame_layout), Some(&points_layout)]);
                // Points are read from the storage buffer, so no vertex buffer.
                let pipeline = scene_pipeline(
                    device,
                    "view3d points",
                    shaders::POINTS,
                    &layout,
                    &[],
                    wgpu::PrimitiveTopology::TriangleList,
                );
                Self {
                    pipeline,
                    points_layout: Some(points_layout),
                }
            }
            PointPath::InstanceBuffer => {
                let layout = pipeline_layout(device, &[Some(frame_layout)]);
                let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];
                let pipeline = scene_pipeline(
                    device,
                    "view3d points (instanced)",
                    shaders::POINTS_INSTANCED,
                    &layout,
                    &[Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<PointVertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &attributes,
                    })],
                    wgpu::PrimitiveTopology::TriangleList,
                );
                Self {
                    pipeline,
                    points_layout: None,
                }
            }
        }
    }
}
