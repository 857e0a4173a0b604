//! 8-bit images → `foxglove.CompressedImage` (JPEG), the schema of `camera/<name>`.

use foxglove::messages::{CompressedImage, Timestamp};
use image::codecs::jpeg::JpegEncoder;

use super::MsgError;

/// Encodes a row-major grayscale image as a JPEG `foxglove.CompressedImage` at `quality`
/// (1–100). The buffer must hold `width × height` bytes.
pub fn gray_to_jpeg(
    stamp_ns: i64,
    frame_id: &str,
    gray: &[u8],
    width: u32,
    height: u32,
    quality: u8,
) -> Result<CompressedImage, MsgError> {
    let invalid = |problem: String| MsgError::Invalid {
        message: "foxglove.CompressedImage",
        field: "data",
        problem,
    };
    if gray.len() != width as usize * height as usize {
        return Err(invalid(format!(
            "{} bytes for a {width}×{height} image",
            gray.len()
        )));
    }
    let mut data = Vec::new();
    JpegEncoder::new_with_quality(&mut data, quality.clamp(1, 100))
        .encode(gray, width, height, image::ExtendedColorType::L8)
        .map_err(|e| invalid(e.to_string()))?;
    let ns = stamp_ns.max(0);
    Ok(CompressedImage {
        timestamp: Some(Timestamp::new(
            u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            (ns % 1_000_000_000) as u32,
        )),
        frame_id: frame_id.to_string(),
        data: data.into(),
        format: "jpeg".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gradient_survives_jpeg_within_a_few_levels() {
        let (w, h) = (32u32, 16u32);
        let gray: Vec<u8> = (0..w * h).map(|i| (i % w * 8) as u8).collect();
        let m = gray_to_jpeg(1_500_000_000, "sensor", &gray, w, h, 90).expect("jpeg");
        assert_eq!(m.format, "jpeg");
        let back = image::load_from_memory_with_format(&m.data, image::ImageFormat::Jpeg)
            .expect("decodes")
            .to_luma8();
        assert_eq!(back.dimensions(), (w, h));
        let worst = back
            .as_raw()
            .iter()
            .zip(&gray)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap_or(0);
        assert!(worst <= 12, "JPEG error {worst} levels");
        assert!(gray_to_jpeg(0, "s", &gray[1..], w, h, 90).is_err());
    }
}
