//! What the adapter can do, and what we do about it: the backend the user asked for
//! ([`BackendChoice`]), the point path its limits allow ([`PointPath`]), and an error handler
//! that keeps a wgpu validation error from taking the console down ([`install_error_handler`]).
//!
//! wgpu's GL backend (llvmpipe without a Vulkan driver, many VMs, remote desktops, older and
//! mobile GPUs) has no storage buffers in the vertex stage (`max_storage_buffers_per_shader_stage`
//! is 0 in egui's WebGL2-class limits, and `DownlevelFlags::VERTEX_STORAGE` is missing): the
//! storage-buffer point renderer cannot even create its bind group layout there.

use std::sync::{Arc, Mutex, PoisonError};

use eframe::egui_wgpu::wgpu;

/// The wgpu backend to use (`--backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum BackendChoice {
    /// Whatever the platform offers, Vulkan/Metal/DX12 before GL.
    #[default]
    Auto,
    /// Vulkan (lavapipe without a GPU).
    Vulkan,
    /// OpenGL / GLES (llvmpipe without a GPU).
    Gl,
    /// Metal (macOS).
    Metal,
    /// Direct3D 12 (Windows).
    Dx12,
}

impl BackendChoice {
    /// The backends wgpu may pick from.
    pub fn backends(self) -> wgpu::Backends {
        match self {
            Self::Auto => wgpu::Backends::PRIMARY | wgpu::Backends::GL,
            Self::Vulkan => wgpu::Backends::VULKAN,
            Self::Gl => wgpu::Backends::GL,
            Self::Metal => wgpu::Backends::METAL,
            Self::Dx12 => wgpu::Backends::DX12,
        }
    }

    /// The name as typed on the command line.
    pub fn label(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Vulkan => "vulkan",
            Self::Gl => "gl",
            Self::Metal => "metal",
            Self::Dx12 => "dx12",
        }
    }
}

/// How the 3D view feeds points to the GPU; both draw the same picture (one triangle per point,
/// the disc cut in the fragment stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointPath {
    /// Points in a storage buffer indexed by `vertex_index / 3`, one non-instanced draw: the
    /// fastest on a software rasteriser (BENCHMARKS.md), needs vertex-stage storage buffers.
    StorageBuffer,
    /// Points as a per-instance vertex buffer, three vertices per instance: runs everywhere.
    InstanceBuffer,
}

impl PointPath {
    /// The storage path where the device allows it (its limits *and* the adapter's downlevel
    /// flags), the instance path otherwise.
    pub fn for_device(adapter: &wgpu::Adapter, device: &wgpu::Device) -> Self {
        let storage = device.limits().max_storage_buffers_per_shader_stage > 0
            && adapter
                .get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::VERTEX_STORAGE);
        if storage {
            Self::StorageBuffer
        } else {
            Self::InstanceBuffer
        }
    }

    /// What the UI and logs call it.
    pub fn label(self) -> &'static str {
        match self {
            Self::StorageBuffer => "storage buffer",
            Self::InstanceBuffer => "instance buffer",
        }
    }
}

/// wgpu errors the device reported instead of aborting: the newest first kept for the screen.
#[derive(Debug, Clone, Default)]
pub struct GpuErrors(Arc<Mutex<GpuErrorLog>>);

#[derive(Debug, Default)]
struct GpuErrorLog {
    count: u64,
    latest: Option<String>,
}

impl GpuErrors {
    /// Records one error.
    pub fn push(&self, text: String) {
        let mut log = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        log.count += 1;
        log.latest = Some(text);
    }

    /// How many errors so far and the newest one.
    pub fn snapshot(&self) -> (u64, Option<String>) {
        let log = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        (log.count, log.latest.clone())
    }
}

/// Replaces wgpu's default uncaptured-error handler (which panics) with one that logs the error
/// with the adapter's name and keeps it in `errors` for the window to show. The frame that hit
/// it may be wrong; the console keeps running.
pub fn install_error_handler(device: &wgpu::Device, adapter: &wgpu::AdapterInfo) -> GpuErrors {
    let errors = GpuErrors::default();
    let sink = errors.clone();
    let name = format!(
        "{} ({:?}, {:?})",
        adapter.name, adapter.backend, adapter.device_type
    );
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
        let text = format!("wgpu error on {name}: {e}");
        tracing::error!("{text}");
        sink.push(text);
    }));
    errors
}
