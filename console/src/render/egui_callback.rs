//! The egui glue: a paint callback that draws the 3D view offscreen in `prepare` and composites
//! it in `paint`. The [`Renderer3d`] must already be in the callback resources.

use std::sync::Arc;

use eframe::egui;
use eframe::egui_wgpu::{self, CallbackResources, CallbackTrait, ScreenDescriptor, wgpu};

use super::adapter::PointPath;
use super::draw_data::{SceneDrawData, ViewFrame};
use super::gpu::Renderer3d;

/// One frame of one 3D view.
pub struct View3dCallback {
    /// Which view (its GPU state is kept per id).
    pub view_id: u64,
    /// Layers drawn in order, each `(generation, data)`; a layer is uploaded only when its
    /// generation changes.
    pub layers: Vec<(u64, Arc<SceneDrawData>)>,
    /// Camera and viewport.
    pub frame: ViewFrame,
    /// Clear colour (RGBA8, gamma space).
    pub background: [u8; 4],
}

impl CallbackTrait for View3dCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(renderer) = resources.get_mut::<Renderer3d>() {
            let layers: Vec<(u64, &SceneDrawData)> =
                self.layers.iter().map(|(g, d)| (*g, d.as_ref())).collect();
            renderer.render_offscreen(
                device,
                queue,
                encoder,
                self.view_id,
                &layers,
                &self.frame,
                self.background,
            );
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        if let Some(renderer) = resources.get::<Renderer3d>() {
            renderer.composite(pass, self.view_id);
        }
    }
}

/// Puts a [`Renderer3d`] into a render state's callback resources (once per device), with the
/// point path the device allows, and returns that path.
pub fn install(render_state: &egui_wgpu::RenderState) -> PointPath {
    let path = PointPath::for_device(&render_state.adapter, &render_state.device);
    install_with(render_state, path);
    path
}

/// [`install`] with a chosen point path (tests draw both paths on one adapter).
pub fn install_with(render_state: &egui_wgpu::RenderState, path: PointPath) {
    let renderer = Renderer3d::new(&render_state.device, render_state.target_format, path);
    render_state
        .renderer
        .write()
        .callback_resources
        .insert(renderer);
}
