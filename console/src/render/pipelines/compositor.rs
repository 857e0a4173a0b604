//! The compositor (`composite.wgsl`): a view's offscreen colour target drawn as a full-screen
//! triangle into egui's render pass, sampled linearly.

use eframe::egui_wgpu::wgpu;

use super::{pipeline_layout, shader_module};
use crate::render::shaders;

/// What compositing needs: the pipeline for egui's target format, the bind group layout of a
/// view's texture and sampler, and the sampler.
pub struct Compositor {
    /// The pipeline.
    pub pipeline: wgpu::RenderPipeline,
    /// Group 0: the view's colour texture (binding 0) and the sampler (binding 1).
    pub layout: wgpu::BindGroupLayout,
    /// Linear: a view rendered below its size (the pacer's resolution scale) is stretched
    /// smoothly; at full size texel and pixel centres coincide, so it is exact.
    pub sampler: wgpu::Sampler,
}

impl Compositor {
    /// Creates the compositor for egui's `target_format`.
    pub fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view3d composite"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = pipeline_layout(device, &[Some(&layout)]);
        let module = shader_module(device, "view3d composite", shaders::COMPOSITE);
        let targets = [Some(wgpu::ColorTargetState {
            format: target_format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("view3d composite"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("view3d composite"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..wgpu::SamplerDescriptor::default()
        });
        Self {
            pipeline,
            layout,
            sampler,
        }
    }
}
