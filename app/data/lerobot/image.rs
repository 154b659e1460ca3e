//! The observation as stored: a 96x96 8-bit RGB PNG, and its pixel histogram.

use super::schema::IMAGE_SHAPE;
use super::{Result, invalid};
use std::path::Path;

/// The 768-bin (3 × 256) pixel histogram of a run of PNG frames.
pub(super) fn histogram<'a>(pngs: impl Iterator<Item = &'a [u8]>, path: &Path) -> Result<Vec<i64>> {
    let mut histogram = vec![0i64; 768];
    for (i, png) in pngs.enumerate() {
        let rgb = decode_png(png).map_err(|what| invalid(path, format!("frame {i}: {what}")))?;
        for px in rgb.chunks_exact(3) {
            for c in 0..3 {
                histogram[c * 256 + px[c] as usize] += 1;
            }
        }
    }
    Ok(histogram)
}

/// Why an observation's PNG cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    #[error("the image is not a readable PNG ({0})")]
    Unreadable(image::ImageError),
    #[error("the image is {width}x{height}, the feature is 96x96")]
    Size { width: u32, height: u32 },
    #[error("the image is {0:?}; LeRobot's 3-channel feature needs 8-bit RGB")]
    Colour(image::ColorType),
    #[error("PNG encoding failed: {0}")]
    Encoding(image::ImageError),
}

/// A 96x96 RGB PNG to its pixels, with a message a person can act on otherwise.
pub fn decode_png(png: &[u8]) -> std::result::Result<Vec<u8>, PngError> {
    let unreadable = PngError::Unreadable;
    // The size first, from the header: a damaged file must not make us allocate gigabytes.
    let (width, height) = image::ImageReader::with_format(std::io::Cursor::new(png), image::ImageFormat::Png).into_dimensions().map_err(unreadable)?;
    if (width as usize, height as usize) != (IMAGE_SHAPE[1], IMAGE_SHAPE[0]) {
        return Err(PngError::Size { width, height });
    }
    let image = image::load_from_memory_with_format(png, image::ImageFormat::Png).map_err(unreadable)?;
    if image.color() != image::ColorType::Rgb8 {
        return Err(PngError::Colour(image.color()));
    }
    Ok(image.into_rgb8().into_raw())
}

/// 96x96 RGB pixels to a PNG file's bytes.
pub fn encode_png(rgb: &[u8]) -> std::result::Result<Vec<u8>, PngError> {
    use image::ImageEncoder;
    let mut out = Vec::with_capacity(16 * 1024);
    image::codecs::png::PngEncoder::new_with_quality(&mut out, image::codecs::png::CompressionType::Fast, image::codecs::png::FilterType::Adaptive)
        .write_image(rgb, IMAGE_SHAPE[1] as u32, IMAGE_SHAPE[0] as u32, image::ExtendedColorType::Rgb8)
        .map_err(PngError::Encoding)?;
    Ok(out)
}
