//! Copies a texture back to the CPU as an image (headless frames, snapshot of the 3D view alone).

use std::sync::mpsc;

use eframe::egui_wgpu::wgpu;
use image::RgbaImage;

/// Why a texture could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ReadbackError {
    /// Only 4-byte RGBA/BGRA formats are read back.
    #[error("texture format {0:?} is not an 8-bit RGBA/BGRA format")]
    Format(wgpu::TextureFormat),
    /// The device did not finish in time, or mapping failed.
    #[error("reading the texture back: {0}")]
    Map(String),
}

/// Reads `texture` (RGBA8 or BGRA8, with `COPY_SRC`) into an RGBA image; waits for the GPU.
pub fn texture_to_image(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
) -> Result<RgbaImage, ReadbackError> {
    use wgpu::TextureFormat as F;
    let bgra = match texture.format() {
        F::Rgba8Unorm | F::Rgba8UnormSrgb => false,
        F::Bgra8Unorm | F::Bgra8UnormSrgb => true,
        other => return Err(ReadbackError::Format(other)),
    };
    let (width, height) = (texture.width(), texture.height());
    let unpadded = width as usize * 4;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize;
    let padded = unpadded.div_ceil(align) * align;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: (padded * height as usize) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("readback"),
    });
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded as u32),
                rows_per_image: None,
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
    let submission = queue.submit(std::iter::once(encoder.finish()));
    let slice = buffer.slice(..);
    let (tx, rx) = mpsc::sync_channel(1);
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: Some(std::time::Duration::from_mins(1)),
        })
        .map_err(|e| ReadbackError::Map(e.to_string()))?;
    rx.recv()
        .map_err(|e| ReadbackError::Map(e.to_string()))?
        .map_err(|e| ReadbackError::Map(e.to_string()))?;
    let mapped = slice
        .get_mapped_range()
        .map_err(|e| ReadbackError::Map(e.to_string()))?;
    let mut data = Vec::with_capacity(unpadded * height as usize);
    for row in mapped.chunks_exact(padded) {
        data.extend_from_slice(&row[..unpadded]);
    }
    drop(mapped);
    buffer.unmap();
    if bgra {
        for px in data.chunks_exact_mut(4) {
            px.swap(0, 2);
        }
    }
    RgbaImage::from_raw(width, height, data)
        .ok_or_else(|| ReadbackError::Map("image size mismatch".into()))
}
