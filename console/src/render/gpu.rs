//! [`Renderer3d`]: the per-view GPU state and the drawing of a frame. One offscreen colour + depth
//! target per view (egui's pass has no depth buffer, TOOLCHAIN.md), drawn in `prepare` and
//! composited in `paint`; the pipelines are built in `pipelines/`, one file per primitive.

use std::collections::HashMap;

use eframe::egui_wgpu::wgpu;

use super::adapter::PointPath;
use super::draw_data::{FrameUniform, SceneDrawData, ViewFrame};
use super::pipelines::compositor::Compositor;
use super::pipelines::lines::lines_pipeline;
use super::pipelines::meshes::mesh_pipeline;
use super::pipelines::points::PointsPipeline;
use super::pipelines::{DEPTH_FORMAT, OFFSCREEN_FORMAT, frame_layout};

/// Pipelines shared by all views and the GPU state of each view, keyed by a view id.
pub struct Renderer3d {
    points: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    mesh: wgpu::RenderPipeline,
    compositor: Compositor,
    frame_layout: wgpu::BindGroupLayout,
    /// The storage path's bind group layout; `None` on the instance path (creating it is what
    /// fails on adapters without vertex-stage storage buffers).
    points_layout: Option<wgpu::BindGroupLayout>,
    point_path: PointPath,
    views: HashMap<u64, ViewGpu>,
}

/// A vertex buffer that grows (doubling) and is rewritten in place.
struct GrowBuffer {
    buffer: Option<wgpu::Buffer>,
    len: u32,
    label: &'static str,
    usage: wgpu::BufferUsages,
    /// Bumped when the buffer is reallocated (bind groups over it must be rebuilt).
    allocation: u64,
}

impl GrowBuffer {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Self {
            buffer: None,
            len: 0,
            label,
            usage: usage | wgpu::BufferUsages::COPY_DST,
            allocation: 0,
        }
    }

    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8], len: usize) {
        self.len = len as u32;
        if bytes.is_empty() {
            return;
        }
        let size = bytes.len() as u64;
        let fits = self.buffer.as_ref().is_some_and(|b| b.size() >= size);
        if !fits {
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                // A quarter of headroom, in whole MiB: clouds grow a little frame to frame, and
                // doubling would hold up to twice a 1 M-point cloud.
                size: (size + size / 4).div_ceil(1 << 20) * (1 << 20),
                usage: self.usage,
                mapped_at_creation: false,
            }));
            self.allocation += 1;
        }
        if let Some(b) = &self.buffer {
            queue.write_buffer(b, 0, bytes);
        }
    }

    fn slice(&self) -> Option<wgpu::BufferSlice<'_>> {
        if self.len == 0 {
            return None;
        }
        self.buffer.as_ref().map(|b| b.slice(..))
    }
}

struct Target {
    size_px: [u32; 2],
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    composite_group: wgpu::BindGroup,
}

/// One layer's buffers (the app splits static, per-cloud and per-frame content into layers so
/// a 1 M-point cloud is not re-uploaded when only the robot moved).
struct LayerGpu {
    points: GrowBuffer,
    /// The points' storage binding and the allocation it was made for.
    points_group: Option<(u64, wgpu::BindGroup)>,
    lines: GrowBuffer,
    triangles: GrowBuffer,
    generation: Option<u64>,
}

impl LayerGpu {
    fn new(point_path: PointPath) -> Self {
        let points_usage = match point_path {
            PointPath::StorageBuffer => wgpu::BufferUsages::STORAGE,
            PointPath::InstanceBuffer => wgpu::BufferUsages::VERTEX,
        };
        Self {
            points: GrowBuffer::new("view3d points", points_usage),
            points_group: None,
            lines: GrowBuffer::new("view3d lines", wgpu::BufferUsages::VERTEX),
            triangles: GrowBuffer::new("view3d triangles", wgpu::BufferUsages::VERTEX),
            generation: None,
        }
    }
}

struct ViewGpu {
    uniform: wgpu::Buffer,
    frame_group: wgpu::BindGroup,
    layers: Vec<LayerGpu>,
    target: Option<Target>,
}

fn unorm8(color: [u8; 4]) -> wgpu::Color {
    let c = |v: u8| f64::from(v) / 255.0;
    wgpu::Color {
        r: c(color[0]),
        g: c(color[1]),
        b: c(color[2]),
        a: c(color[3]),
    }
}

impl Renderer3d {
    /// Creates the pipelines; `composite_format` is the format of egui's render target and
    /// `point_path` what the device allows ([`PointPath::for_device`]).
    pub fn new(
        device: &wgpu::Device,
        composite_format: wgpu::TextureFormat,
        point_path: PointPath,
    ) -> Self {
        let frame_layout = frame_layout(device);
        let points = PointsPipeline::new(device, point_path, &frame_layout);
        Self {
            points: points.pipeline,
            lines: lines_pipeline(device, &frame_layout),
            mesh: mesh_pipeline(device, &frame_layout),
            compositor: Compositor::new(device, composite_format),
            frame_layout,
            points_layout: points.points_layout,
            point_path,
            views: HashMap::new(),
        }
    }

    /// How points reach the GPU on this device.
    pub fn point_path(&self) -> PointPath {
        self.point_path
    }

    /// Uploads each layer whose generation is new for this view, then draws the layers in order
    /// into the view's offscreen target (created or resized to `frame.size_px`), cleared to
    /// `background` (RGBA8, gamma space).
    #[allow(clippy::too_many_arguments)] // one call site per frontend; a struct would only rename them
    pub fn render_offscreen(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        view_id: u64,
        layers: &[(u64, &SceneDrawData)],
        frame: &ViewFrame,
        background: [u8; 4],
    ) {
        let frame_layout = &self.frame_layout;
        let view = self.views.entry(view_id).or_insert_with(|| {
            let uniform = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("view3d frame"),
                size: size_of::<FrameUniform>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let frame_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("view3d frame"),
                layout: frame_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                }],
            });
            ViewGpu {
                uniform,
                frame_group,
                layers: Vec::new(),
                target: None,
            }
        });
        view.layers.truncate(layers.len());
        while view.layers.len() < layers.len() {
            view.layers.push(LayerGpu::new(self.point_path));
        }
        for (gpu, (generation, data)) in view.layers.iter_mut().zip(layers) {
            if gpu.generation == Some(*generation) {
                continue;
            }
            gpu.points.write(
                device,
                queue,
                bytemuck::cast_slice(&data.points),
                data.points.len(),
            );
            gpu.lines.write(
                device,
                queue,
                bytemuck::cast_slice(&data.lines),
                data.lines.len(),
            );
            gpu.triangles.write(
                device,
                queue,
                bytemuck::cast_slice(&data.triangles),
                data.triangles.len(),
            );
            gpu.generation = Some(*generation);
            let allocation = gpu.points.allocation;
            if gpu
                .points_group
                .as_ref()
                .is_none_or(|(a, _)| *a != allocation)
                && let Some(buffer) = &gpu.points.buffer
                && let Some(points_layout) = &self.points_layout
            {
                let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("view3d points"),
                    layout: points_layout,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buffer.as_entire_binding(),
                    }],
                });
                gpu.points_group = Some((allocation, group));
            }
        }
        queue.write_buffer(
            &view.uniform,
            0,
            bytemuck::bytes_of(&FrameUniform::from(frame)),
        );
        let size_px = [frame.size_px[0].max(1), frame.size_px[1].max(1)];
        if view.target.as_ref().is_none_or(|t| t.size_px != size_px) {
            view.target = Some(make_target(
                device,
                &self.compositor.layout,
                &self.compositor.sampler,
                size_px,
            ));
        }
        let Some(target) = &view.target else {
            return;
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("view3d"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color_view,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(unorm8(background)),
                    store: wgpu::StoreOp::Store,
                },
                depth_slice: None,
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &view.frame_group, &[]);
        for layer in &view.layers {
            if let Some(slice) = layer.triangles.slice() {
                pass.set_pipeline(&self.mesh);
                pass.set_vertex_buffer(0, slice);
                pass.draw(0..layer.triangles.len, 0..1);
            }
            if let Some(slice) = layer.lines.slice() {
                pass.set_pipeline(&self.lines);
                pass.set_vertex_buffer(0, slice);
                pass.draw(0..layer.lines.len, 0..1);
            }
            match self.point_path {
                PointPath::StorageBuffer => {
                    if layer.points.len > 0
                        && let Some((_, group)) = &layer.points_group
                    {
                        pass.set_pipeline(&self.points);
                        pass.set_bind_group(1, group, &[]);
                        pass.draw(0..3 * layer.points.len, 0..1);
                    }
                }
                PointPath::InstanceBuffer => {
                    if let Some(slice) = layer.points.slice() {
                        pass.set_pipeline(&self.points);
                        pass.set_vertex_buffer(0, slice);
                        pass.draw(0..3, 0..layer.points.len);
                    }
                }
            }
        }
    }

    /// Draws the view's offscreen target into egui's pass (whose viewport egui has set to the
    /// view's rectangle). Nothing is drawn for a view never rendered.
    pub fn composite(&self, pass: &mut wgpu::RenderPass<'_>, view_id: u64) {
        let Some(target) = self.views.get(&view_id).and_then(|v| v.target.as_ref()) else {
            return;
        };
        pass.set_pipeline(&self.compositor.pipeline);
        pass.set_bind_group(0, &target.composite_group, &[]);
        pass.draw(0..3, 0..1);
    }

    /// The offscreen colour texture of a view (for reading the 3D view back alone).
    pub fn view_texture(&self, view_id: u64) -> Option<&wgpu::Texture> {
        self.views
            .get(&view_id)
            .and_then(|v| v.target.as_ref())
            .map(|t| &t.color)
    }
}

fn make_target(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    size_px: [u32; 2],
) -> Target {
    let size = wgpu::Extent3d {
        width: size_px[0],
        height: size_px[1],
        depth_or_array_layers: 1,
    };
    let texture = |label, format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let color = texture(
        "view3d color",
        OFFSCREEN_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC,
    );
    let depth = texture(
        "view3d depth",
        DEPTH_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
    );
    let color_view = color.create_view(&wgpu::TextureViewDescriptor::default());
    let depth_view = depth.create_view(&wgpu::TextureViewDescriptor::default());
    let composite_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("view3d composite"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&color_view),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    });
    Target {
        size_px,
        color,
        color_view,
        depth_view,
        composite_group,
    }
}
