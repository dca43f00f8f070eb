//! A tracker's mask as a ROS image message, made a [`Mask`].
//!
//! Trackers publish label images: `mono8` / `8UC1` (or `mono16` / `16UC1`) whose value is an
//! object index (SAM-Track) or 0 / 255, or a `CompressedImage` holding a PNG. A pixel is the
//! robot when its label is one of the chosen object ids, or, with none chosen, when it is
//! non-zero, the same rule as the dataset format's masks. Colour encodings and lossy
//! compression are refused: a colour is not an object id, and JPEG's ringing would turn
//! the background at the robot's edge into foreground.

use std::path::Path;

use crate::ros::{CompressedImage, Image};

/// The labels of a raw label image, row-major (`height` x `width`), padding dropped.
///
/// # Errors
/// An encoding other than 8- or 16-bit single-channel, or a data buffer that does not hold
/// `height` rows of `step` bytes.
pub fn image_labels(image: &Image) -> Result<Vec<u16>, String> {
    let bytes_per_pixel = match image.encoding.as_str() {
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        other => {
            return Err(format!(
                "image encoding `{other}` is not a label image: masks are mono8, 8UC1, mono16 or 16UC1 (object ids, not colours)"
            ));
        }
    };
    let (height, width, step) = (image.height as usize, image.width as usize, image.step as usize);
    if step < width * bytes_per_pixel {
        return Err(format!("step {step} is less than width {width} x {bytes_per_pixel} byte(s)"));
    }
    if image.data.len() < height * step {
        return Err(format!(
            "data holds {} bytes, {height} rows of step {step} need {}",
            image.data.len(),
            height * step
        ));
    }
    let big_endian = image.is_bigendian != 0;
    let mut labels = Vec::with_capacity(height * width);
    for row in 0..height {
        let line = &image.data[row * step..row * step + width * bytes_per_pixel];
        if bytes_per_pixel == 1 {
            labels.extend(line.iter().map(|&b| u16::from(b)));
        } else {
            labels.extend(line.chunks_exact(2).map(|pair| {
                let pair = [pair[0], pair[1]];
                if big_endian { u16::from_be_bytes(pair) } else { u16::from_le_bytes(pair) }
            }));
        }
    }
    Ok(labels)
}

/// Whether a compressed image's format is PNG (`png`, or image_transport's
/// `mono8; png compressed` style).
pub fn is_png(image: &CompressedImage) -> bool {
    image.format.to_ascii_lowercase().contains("png") && image.data.starts_with(b"\x89PNG")
}

/// Refuses a compressed image that is not a PNG, naming its format.
///
/// # Errors
/// A JPEG or any other format.
pub fn check_png(image: &CompressedImage) -> Result<(), String> {
    if is_png(image) {
        Ok(())
    } else {
        Err(format!(
            "compressed image format `{}` is not PNG: masks must be lossless (republish them as png)",
            image.format
        ))
    }
}

/// The name a bag message's mask goes by in errors (a PNG decoder wants a path).
pub fn message_name(file: &Path, topic: &str, sequence: u64) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("{}#{topic}[{sequence}]", file.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::{Header, Time};

    fn image(encoding: &str, width: u32, step: u32, data: Vec<u8>, is_bigendian: u8) -> Image {
        Image {
            header: Header { stamp: Time { sec: 0, nanosec: 0 }, frame_id: String::new() },
            height: 2,
            width,
            encoding: encoding.into(),
            is_bigendian,
            step,
            data,
        }
    }

    #[test]
    fn labels_are_read_per_pixel_with_row_padding_skipped() {
        // 2 x 3, step 4 (one padding byte per row that must not be read).
        let labels = image_labels(&image("mono8", 3, 4, vec![0, 1, 2, 9, 3, 0, 1, 9], 0)).unwrap();
        assert_eq!(labels, vec![0, 1, 2, 3, 0, 1]);
    }

    #[test]
    fn sixteen_bit_labels_honour_the_byte_order() {
        assert_eq!(image_labels(&image("16UC1", 1, 2, vec![0, 1, 1, 0], 0)).unwrap(), vec![256, 1]);
        assert_eq!(image_labels(&image("mono16", 1, 2, vec![0, 1, 1, 0], 1)).unwrap(), vec![1, 256]);
    }

    #[test]
    fn colour_images_and_short_buffers_are_refused() {
        let error = image_labels(&image("rgb8", 1, 3, vec![0; 6], 0)).unwrap_err();
        assert!(error.contains("`rgb8` is not a label image"), "{error}");
        let error = image_labels(&image("mono8", 3, 3, vec![0; 5], 0)).unwrap_err();
        assert!(error.contains("data holds 5 bytes"), "{error}");
    }
}
