//! Offscreen frames without a window or a display: egui runs the console UI, egui_wgpu and our
//! 3D renderer draw into a texture, and the texture is read back to an image. Used by
//! `spirit-console --headless`, the README's screenshots, and benchmarks.

use std::sync::Arc;

use eframe::egui;
use eframe::egui_wgpu::{self, RenderState, ScreenDescriptor, wgpu};
use image::RgbaImage;

use crate::app::ConsoleApp;
use crate::render::{self, BackendChoice, texture_to_image};

/// Which adapters to prefer: CPU ones first (deterministic frames, as on CI), unless asked for
/// the GPU (benchmarks on a real card).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterPreference {
    /// Software rasteriser (lavapipe, llvmpipe) first.
    Cpu,
    /// A discrete or integrated GPU first.
    Gpu,
}

/// How eframe (a window) and the headless renderer create their device: the backends of
/// `backend` (with `Auto`, `WGPU_BACKEND` still applies), adapters sorted by `preference` and by
/// backend (Vulkan, Metal, DX12 before GL), only those that can present to the window's surface,
/// and the device's limits as egui asks for them (WebGL2-class on GL).
pub fn wgpu_setup(
    preference: AdapterPreference,
    backend: BackendChoice,
) -> egui_wgpu::WgpuSetupCreateNew {
    let mut setup = egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    setup.instance_descriptor.backends = match backend {
        BackendChoice::Auto => wgpu::Backends::from_env().unwrap_or_else(|| backend.backends()),
        other => other.backends(),
    };
    setup
        .instance_descriptor
        .backends
        .remove(wgpu::Backends::BROWSER_WEBGPU);
    setup.native_adapter_selector = Some(Arc::new(move |adapters, surface| {
        let mut adapters: Vec<&wgpu::Adapter> = adapters
            .iter()
            .filter(|a| surface.is_none_or(|s| a.is_surface_supported(s)))
            .collect();
        adapters.sort_by_key(|a| {
            let info = a.get_info();
            let backend = match info.backend {
                wgpu::Backend::Vulkan => 0,
                wgpu::Backend::Metal => 1,
                wgpu::Backend::Dx12 => 2,
                wgpu::Backend::Gl => 4,
                _ => 7,
            };
            let kind = match (info.device_type, preference) {
                (wgpu::DeviceType::Cpu, AdapterPreference::Cpu)
                | (wgpu::DeviceType::DiscreteGpu, AdapterPreference::Gpu) => 0,
                (wgpu::DeviceType::IntegratedGpu, AdapterPreference::Gpu) => 1,
                _ => 2,
            };
            (kind, backend)
        });
        adapters.first().map(|a| (*a).clone()).ok_or_else(|| {
            format!(
                "no wgpu adapter for --backend {} (install mesa-vulkan-drivers for lavapipe, or \
                 libegl1 libgl1-mesa-dri for GL)",
                backend.label()
            )
        })
    }));
    setup
}

/// A render state created without a display, with the [`render::Renderer3d`] installed (the
/// point path its device allows) and wgpu errors logged instead of aborting.
pub fn render_state(preference: AdapterPreference) -> Result<RenderState, String> {
    render_state_on(preference, BackendChoice::Auto)
}

/// [`render_state`] on the chosen backend.
pub fn render_state_on(
    preference: AdapterPreference,
    backend: BackendChoice,
) -> Result<RenderState, String> {
    let setup = egui_wgpu::WgpuSetup::CreateNew(wgpu_setup(preference, backend));
    let instance = pollster::block_on(setup.new_instance());
    let state = pollster::block_on(RenderState::create(
        &egui_wgpu::WgpuConfiguration {
            wgpu_setup: setup,
            ..Default::default()
        },
        &instance,
        None,
        egui_wgpu::RendererOptions {
            // Same texture filtering on every adapter: stable snapshots.
            predictable_texture_filtering: true,
            ..egui_wgpu::RendererOptions::default()
        },
    ))
    .map_err(|e| {
        format!(
            "creating the wgpu device (--backend {}): {e}",
            backend.label()
        )
    })?;
    render::install_error_handler(&state.device, &state.adapter.get_info());
    render::install(&state);
    Ok(state)
}

/// Renders console frames offscreen.
pub struct HeadlessRenderer {
    state: RenderState,
    ctx: egui::Context,
    size_px: [u32; 2],
    pixels_per_point: f32,
}

impl HeadlessRenderer {
    /// Frames of `size_px` physical pixels on a new device of `backend`.
    pub fn new(
        size_px: [u32; 2],
        preference: AdapterPreference,
        backend: BackendChoice,
    ) -> Result<Self, String> {
        if size_px[0] == 0 || size_px[1] == 0 || size_px[0] > 8192 || size_px[1] > 8192 {
            return Err(format!(
                "frame size {}x{} must be 1–8192 pixels each way",
                size_px[0], size_px[1]
            ));
        }
        let state = render_state_on(preference, backend)?;
        let ctx = egui::Context::default();
        ctx.set_theme(egui::Theme::Dark);
        Ok(Self {
            state,
            ctx,
            size_px,
            pixels_per_point: 1.0,
        })
    }

    /// The egui context the frames run in (to wake, as a window's would be).
    pub fn context(&self) -> &egui::Context {
        &self.ctx
    }

    /// The adapter in use (CI asserts it is a CPU one).
    pub fn adapter_info(&self) -> wgpu::AdapterInfo {
        self.state.adapter.get_info()
    }

    /// Runs one frame of `app` at `time_secs` and returns the image.
    pub fn render(&mut self, app: &mut ConsoleApp, time_secs: f64) -> Result<RgbaImage, String> {
        let ppp = self.pixels_per_point;
        let size_points = egui::vec2(self.size_px[0] as f32 / ppp, self.size_px[1] as f32 / ppp);
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, size_points)),
            time: Some(time_secs),
            ..egui::RawInput::default()
        };
        let output = self.ctx.run_ui(input, |ui| {
            app.logic(ui.ctx());
            app.show(ui);
        });
        self.paint(output)
    }

    fn paint(&mut self, mut output: egui::FullOutput) -> Result<RgbaImage, String> {
        let device = &self.state.device;
        let queue = &self.state.queue;
        let mut renderer = self.state.renderer.write();
        for (id, deltas) in output.textures_delta.set.drain() {
            for delta in &deltas {
                renderer.update_texture(device, queue, id, delta);
            }
        }
        let screen = ScreenDescriptor {
            size_in_pixels: self.size_px,
            pixels_per_point: self.pixels_per_point,
        };
        let primitives = self
            .ctx
            .tessellate(std::mem::take(&mut output.shapes), self.pixels_per_point);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("headless frame"),
        });
        let user = renderer.update_buffers(device, queue, &mut encoder, &primitives, &screen);
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("headless frame"),
            size: wgpu::Extent3d {
                width: self.size_px[0],
                height: self.size_px[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: self.state.target_format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        {
            let mut pass = encoder
                .begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("headless egui"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &view,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                            store: wgpu::StoreOp::Store,
                        },
                        depth_slice: None,
                    })],
                    ..Default::default()
                })
                .forget_lifetime();
            renderer.render(&mut pass, &primitives, &screen);
        }
        queue.submit(user.into_iter().chain(std::iter::once(encoder.finish())));
        for id in output.textures_delta.free.drain() {
            renderer.free_texture(&id);
        }
        drop(renderer);
        texture_to_image(device, queue, &texture).map_err(|e| e.to_string())
    }
}
