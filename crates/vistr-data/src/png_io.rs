//! Mask PNG decoding (every colour type the format allows, by the non-zero rule or by object
//! ids) and encoding (1-bit binary masks, 8-bit palette label masks).

use std::io::{BufReader, Cursor};
use std::path::Path;

use png::{BitDepth, ColorType, Transformations};

use crate::error::{DataError, Result};
use crate::labels::{LabelMask, sam_track_palette};
use crate::mask::Mask;
use crate::object_ids::ObjectIds;

/// Decodes a mask PNG file, checking it is `height` x `width`.
///
/// Any non-zero sample is foreground: a non-zero gray level, a non-black
/// colour (alpha is ignored), a non-zero palette index (the raw index, not
/// its colour: SAM-Track's palettes map object ids to colours).
pub fn read_mask_png(path: &Path, height: usize, width: usize) -> Result<Mask> {
    read_mask_png_labels(path, height, width, None)
}

/// Decodes mask PNG bytes; `path` names them in errors.
pub fn decode_mask_png(path: &Path, bytes: &[u8], height: usize, width: usize) -> Result<Mask> {
    decode_mask_png_labels(path, bytes, height, width, None)
}

/// As [`read_mask_png`], with the dataset's object ids: see [`decode_mask_png_labels`].
pub fn read_mask_png_labels(path: &Path, height: usize, width: usize, ids: Option<&ObjectIds>) -> Result<Mask> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    decode_mask_png_labels(path, &bytes, height, width, ids)
}

/// Decodes mask PNG bytes (`path` names them in errors) with the dataset's object ids.
///
/// With `ids` `None` this is [`decode_mask_png`]: any non-zero sample is foreground. With
/// ids, a pixel is foreground when its *label* is one of them: its palette index (indexed
/// PNGs) or its gray level (grayscale of any depth, alpha ignored).
///
/// # Errors
/// Beyond an unreadable PNG or one of the wrong size: under ids, an RGB or RGBA mask
/// (colours are not ids), and a PNG whose bit depth cannot hold the largest id (a 1-bit mask
/// under ids 1,3: it is a binary mask, not a labelled one).
pub fn decode_mask_png_labels(
    path: &Path,
    bytes: &[u8],
    height: usize,
    width: usize,
    ids: Option<&ObjectIds>,
) -> Result<Mask> {
    let png_error = |e: png::DecodingError| DataError::Png { path: path.to_path_buf(), message: e.to_string() };
    let mask_error = |message: String| DataError::Mask { path: path.to_path_buf(), message };
    let mut decoder = png::Decoder::new(BufReader::new(Cursor::new(bytes)));
    // Raw samples: palette indices stay indices, sub-byte depths stay packed.
    decoder.set_transformations(Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(png_error)?;
    let info = reader.info();
    let (found_width, found_height) = (info.width as usize, info.height as usize);
    if (found_height, found_width) != (height, width) {
        return Err(mask_error(format!(
            "mask is {found_height} x {found_width} (height x width), the manifest says {height} x {width}"
        )));
    }
    let (color_type, bit_depth) = (info.color_type, info.bit_depth);
    // A 1-bit image under ids that are only `1` reads as without ids: keep its fast path.
    let labels = match ids {
        Some(ids) => Some(LabelTable::new(path, ids, color_type, bit_depth)?).filter(|t| !t.is_nonzero_rule()),
        None => None,
    };
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| DataError::Png { path: path.to_path_buf(), message: "image too large".into() })?;
    let mut buffer = vec![0; size];
    let output = reader.next_frame(&mut buffer).map_err(png_error)?;
    let line_size = output.line_size;

    let mut mask = Mask::new(height, width);
    for row in 0..height {
        let line = &buffer[row * line_size..(row + 1) * line_size];
        match &labels {
            None => pack_row(line, color_type, bit_depth, width, mask.row_words_mut(row)),
            Some(table) => table.pack_row(line, width, mask.row_words_mut(row)),
        }
    }
    Ok(mask)
}

/// Decodes a labelled mask PNG (`path` names it in errors) into its labels, whatever its size:
/// each pixel's palette index (indexed PNGs) or gray level (grayscale of any depth, alpha
/// ignored). What an importer stores when object ids choose the robot, so that the dataset
/// keeps every object and its manifest says which are the robot.
///
/// # Errors
/// An unreadable PNG, an RGB or RGBA one (colours are not labels), or a 16-bit label above
/// 255 (a [`LabelMask`] holds 8-bit labels).
pub fn decode_label_png(path: &Path, bytes: &[u8]) -> Result<LabelMask> {
    let png_error = |e: png::DecodingError| DataError::Png { path: path.to_path_buf(), message: e.to_string() };
    let mut decoder = png::Decoder::new(BufReader::new(Cursor::new(bytes)));
    decoder.set_transformations(Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(png_error)?;
    let info = reader.info();
    let (width, height, color_type, bit_depth) =
        (info.width as usize, info.height as usize, info.color_type, info.bit_depth);
    if matches!(color_type, ColorType::Rgb | ColorType::Rgba) {
        return Err(DataError::Mask {
            path: path.to_path_buf(),
            message: "an RGB or RGBA mask holds colours, not object labels: use a palette-indexed or grayscale mask"
                .into(),
        });
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| DataError::Png { path: path.to_path_buf(), message: "image too large".into() })?;
    let mut buffer = vec![0; size];
    let line_size = reader.next_frame(&mut buffer).map_err(png_error)?.line_size;
    // `BitDepth`'s discriminants are the bits per sample.
    let bits = bit_depth as usize;
    let channels = if color_type == ColorType::GrayscaleAlpha { 2 } else { 1 };
    let mut labels = LabelMask::new(height, width);
    for row in 0..height {
        let line = &buffer[row * line_size..(row + 1) * line_size];
        for col in 0..width {
            let label = match bits {
                1 | 2 | 4 => {
                    let per_byte = 8 / bits;
                    let shift = 8 - bits * (col % per_byte + 1);
                    u16::from((line[col / per_byte] >> shift) & ((1u8 << bits) - 1))
                }
                8 => u16::from(line[col * channels]),
                _ => u16::from_be_bytes([line[col * channels * 2], line[col * channels * 2 + 1]]),
            };
            let label = u8::try_from(label).map_err(|_| DataError::Mask {
                path: path.to_path_buf(),
                message: format!(
                    "label {label} at row {row}, column {col} is above 255, the largest a labelled mask holds"
                ),
            })?;
            labels.set(row, col, label);
        }
    }
    Ok(labels)
}

/// Which labels are foreground, for one PNG's sample layout.
struct LabelTable {
    /// Bits per label sample: 1, 2, 4, 8 or 16.
    bits: usize,
    /// Bytes per pixel for byte-aligned samples (a gray-alpha pixel's alpha is skipped).
    pixel_bytes: usize,
    /// Per label below 256, whether it is foreground.
    small: [bool; 256],
    /// The ids, for 16-bit labels.
    ids: ObjectIds,
}

impl LabelTable {
    fn new(path: &Path, ids: &ObjectIds, color_type: ColorType, bit_depth: BitDepth) -> Result<Self> {
        let refuse = |message: String| DataError::Mask { path: path.to_path_buf(), message };
        if matches!(color_type, ColorType::Rgb | ColorType::Rgba) {
            return Err(refuse(format!(
                "an {} mask holds colours, not object ids: with `object_ids` ({ids}) set in the manifest, masks \
                 must be palette-indexed or grayscale",
                if color_type == ColorType::Rgb { "RGB" } else { "RGBA" }
            )));
        }
        let bits = bit_depth as usize;
        let largest = (1u32 << bits) - 1;
        if u32::from(ids.max()) > largest {
            return Err(refuse(format!(
                "a {bits}-bit mask holds labels 0..={largest}, so object id {} (of `object_ids` {ids}) cannot appear \
                 in it: a labelled mask needs a deeper image",
                ids.max()
            )));
        }
        let channels = if color_type == ColorType::GrayscaleAlpha { 2 } else { 1 };
        let mut small = [false; 256];
        for &id in ids.as_slice() {
            if let Some(slot) = small.get_mut(usize::from(id)) {
                *slot = true;
            }
        }
        Ok(Self { bits, pixel_bytes: channels * bits.div_ceil(8), small, ids: ids.clone() })
    }

    /// Whether the ids pick exactly the non-zero labels (a 1-bit image under id 1).
    fn is_nonzero_rule(&self) -> bool {
        self.bits == 1
    }

    fn pack_row(&self, line: &[u8], width: usize, words: &mut [u64]) {
        let mut set = |col: usize| words[col / 64] |= 1 << (col % 64);
        match self.bits {
            2 | 4 => {
                let bits = self.bits;
                let per_byte = 8 / bits;
                let sample_mask = (1u8 << bits) - 1;
                for col in 0..width {
                    let shift = 8 - bits * (col % per_byte + 1);
                    if self.small[usize::from((line[col / per_byte] >> shift) & sample_mask)] {
                        set(col);
                    }
                }
            }
            8 => {
                for (col, pixel) in line.chunks_exact(self.pixel_bytes).take(width).enumerate() {
                    if self.small[usize::from(pixel[0])] {
                        set(col);
                    }
                }
            }
            _ => {
                for (col, pixel) in line.chunks_exact(self.pixel_bytes).take(width).enumerate() {
                    if self.ids.contains(u16::from_be_bytes([pixel[0], pixel[1]])) {
                        set(col);
                    }
                }
            }
        }
    }
}

/// Packs one raw PNG row into mask words (LSB-first columns).
fn pack_row(line: &[u8], color_type: ColorType, bit_depth: BitDepth, width: usize, words: &mut [u64]) {
    match (color_type, bit_depth) {
        // 1-bit rows are already bit-packed, most significant bit first.
        (ColorType::Grayscale | ColorType::Indexed, BitDepth::One) => {
            // Eight bytes at a time: read big-endian, byte 0 is the word's top byte;
            // reversing the word's bits then puts it at the bottom, its bits reversed too.
            let mut chunks = line.chunks_exact(8);
            for (word, chunk) in words.iter_mut().zip(&mut chunks) {
                *word |= u64::from_be_bytes(chunk.try_into().expect("8 bytes")).reverse_bits();
            }
            let done = line.len() - chunks.remainder().len();
            for (k, &byte) in chunks.remainder().iter().enumerate() {
                let index = done + k;
                words[index / 8] |= u64::from(byte.reverse_bits()) << ((index % 8) * 8);
            }
            // The PNG row's padding bits past `width` are unspecified: clear them.
            if !width.is_multiple_of(64) {
                let last = words.len() - 1;
                words[last] &= (1u64 << (width % 64)) - 1;
            }
        }
        (ColorType::Grayscale | ColorType::Indexed, BitDepth::Two | BitDepth::Four) => {
            let bits = if bit_depth == BitDepth::Two { 2 } else { 4 };
            let per_byte = 8 / bits;
            let sample_mask = (1u8 << bits) - 1;
            for col in 0..width {
                let byte = line[col / per_byte];
                let shift = 8 - bits * (col % per_byte + 1);
                if (byte >> shift) & sample_mask != 0 {
                    words[col / 64] |= 1 << (col % 64);
                }
            }
        }
        _ => {
            // Byte-aligned samples: a pixel is foreground when any byte of its
            // colour channels is non-zero; alpha bytes are skipped.
            let bytes_per_sample = if bit_depth == BitDepth::Sixteen { 2 } else { 1 };
            let (channels, colour_channels) = match color_type {
                ColorType::Grayscale | ColorType::Indexed => (1, 1),
                ColorType::GrayscaleAlpha => (2, 1),
                ColorType::Rgb => (3, 3),
                ColorType::Rgba => (4, 3),
            };
            let pixel_bytes = channels * bytes_per_sample;
            let colour_bytes = colour_channels * bytes_per_sample;
            for (col, pixel) in line.chunks_exact(pixel_bytes).take(width).enumerate() {
                if pixel[..colour_bytes].iter().any(|&b| b != 0) {
                    words[col / 64] |= 1 << (col % 64);
                }
            }
        }
    }
}

/// Encodes a mask as a 1-bit grayscale PNG (0 background, 1 foreground).
pub fn encode_mask_png(mask: &Mask) -> Vec<u8> {
    let (height, width) = (mask.height(), mask.width());
    let line_size = width.div_ceil(8);
    let mut raw = vec![0u8; height * line_size];
    for row in 0..height {
        let line = &mut raw[row * line_size..(row + 1) * line_size];
        for (index, byte) in line.iter_mut().enumerate() {
            let word = mask.row_words(row)[index / 8];
            *byte = ((word >> ((index % 8) * 8)) as u8).reverse_bits();
        }
    }
    let mut out = Vec::with_capacity(raw.len() / 8 + 128);
    {
        let mut encoder = png::Encoder::new(&mut out, width as u32, height as u32);
        encoder.set_color(ColorType::Grayscale);
        encoder.set_depth(BitDepth::One);
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().expect("writing a PNG header to memory cannot fail");
        writer.write_image_data(&raw).expect("the row buffer matches the header");
    }
    out
}

/// Encodes a labelled mask as an 8-bit palette PNG whose index is the label, with
/// SAM-Track's colours ([`crate::sam_track_palette`]) for labels 0 up to the largest present.
pub fn encode_label_png(labels: &LabelMask) -> Vec<u8> {
    let (height, width) = (labels.height(), labels.width());
    let largest = labels.labels().iter().copied().max().unwrap_or(0);
    let mut out = Vec::with_capacity(labels.labels().len() / 16 + 256);
    {
        let mut encoder = png::Encoder::new(&mut out, width as u32, height as u32);
        encoder.set_color(ColorType::Indexed);
        encoder.set_depth(BitDepth::Eight);
        encoder.set_palette(sam_track_palette(usize::from(largest) + 1));
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().expect("writing a PNG header to memory cannot fail");
        writer.write_image_data(labels.labels()).expect("the label buffer matches the header");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(height: usize, width: usize) -> Mask {
        Mask::from_fn(height, width, |r, c| (r * 31 + c * 17) % 7 < 3)
    }

    fn encode_raw(
        width: u32,
        height: u32,
        color: ColorType,
        depth: BitDepth,
        raw: &[u8],
        palette: Option<Vec<u8>>,
    ) -> Vec<u8> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(color);
        encoder.set_depth(depth);
        if let Some(palette) = palette {
            encoder.set_palette(palette);
        }
        let mut writer = encoder.write_header().unwrap();
        writer.write_image_data(raw).unwrap();
        drop(writer);
        out
    }

    #[test]
    fn one_bit_round_trip_at_awkward_widths() {
        for (h, w) in [(1, 1), (3, 7), (5, 64), (4, 65), (9, 130), (2, 200), (3, 640)] {
            let mask = sample(h, w);
            let decoded = decode_mask_png(Path::new("m.png"), &encode_mask_png(&mask), h, w).unwrap();
            assert_eq!(decoded, mask, "{h} x {w}");
        }
    }

    #[test]
    fn every_colour_type_reads_non_zero_as_foreground() {
        let (h, w) = (3, 5);
        let mask = sample(h, w);
        let pixels: Vec<bool> = (0..h * w).map(|i| mask.get(i / w, i % w)).collect();
        let gray8: Vec<u8> = pixels.iter().map(|&p| if p { 200 } else { 0 }).collect();
        let gray16: Vec<u8> = pixels.iter().flat_map(|&p| if p { [0u8, 1] } else { [0, 0] }).collect();
        // Foreground is a dark non-black colour; the background has full alpha.
        let rgba: Vec<u8> = pixels.iter().flat_map(|&p| if p { [0u8, 0, 3, 255] } else { [0, 0, 0, 255] }).collect();
        let rgb: Vec<u8> = pixels.iter().flat_map(|&p| if p { [1u8, 0, 0] } else { [0, 0, 0] }).collect();
        // Palette index 2 is black in colour but a non-zero index: foreground.
        let indexed: Vec<u8> = pixels.iter().map(|&p| if p { 2 } else { 0 }).collect();
        let palette = vec![0, 0, 0, 255, 255, 255, 0, 0, 0];
        let cases = [
            encode_raw(w as u32, h as u32, ColorType::Grayscale, BitDepth::Eight, &gray8, None),
            encode_raw(w as u32, h as u32, ColorType::Grayscale, BitDepth::Sixteen, &gray16, None),
            encode_raw(w as u32, h as u32, ColorType::Rgba, BitDepth::Eight, &rgba, None),
            encode_raw(w as u32, h as u32, ColorType::Rgb, BitDepth::Eight, &rgb, None),
            encode_raw(w as u32, h as u32, ColorType::Indexed, BitDepth::Eight, &indexed, Some(palette)),
        ];
        for (index, bytes) in cases.iter().enumerate() {
            assert_eq!(decode_mask_png(Path::new("m.png"), bytes, h, w).unwrap(), mask, "case {index}");
        }
    }

    #[test]
    fn object_ids_pick_labels_and_refuse_colours() {
        let (h, w) = (2, 70);
        let labels = LabelMask::from_fn(h, w, |r, c| ((r + c) % 4) as u8);
        let ids = ObjectIds::new([1, 3]).unwrap();
        let png = encode_label_png(&labels);
        let picked = decode_mask_png_labels(Path::new("m.png"), &png, h, w, Some(&ids)).unwrap();
        assert_eq!(picked, labels.foreground(Some(&ids)));
        assert_eq!(decode_mask_png(Path::new("m.png"), &png, h, w).unwrap(), labels.foreground(None));
        // A 1-bit mask under id 1 alone is read as it is without ids.
        let mask = sample(h, w);
        let one = ObjectIds::new([1]).unwrap();
        let binary = encode_mask_png(&mask);
        assert_eq!(decode_mask_png_labels(Path::new("m.png"), &binary, h, w, Some(&one)).unwrap(), mask);
        let error = decode_mask_png_labels(Path::new("b.png"), &binary, h, w, Some(&ids)).unwrap_err().to_string();
        assert!(error.starts_with("b.png: a 1-bit mask holds labels 0..=1, so object id 3"), "{error}");
        let rgb = encode_raw(w as u32, h as u32, ColorType::Rgb, BitDepth::Eight, &vec![0; h * w * 3], None);
        let error = decode_mask_png_labels(Path::new("c.png"), &rgb, h, w, Some(&ids)).unwrap_err().to_string();
        assert!(error.starts_with("c.png: an RGB mask holds colours, not object ids"), "{error}");
    }

    #[test]
    fn wrong_size_names_the_file() {
        let bytes = encode_mask_png(&sample(4, 6));
        let error = decode_mask_png(Path::new("runs/a/masks/000003.png"), &bytes, 4, 7).unwrap_err();
        assert_eq!(
            error.to_string(),
            "runs/a/masks/000003.png: mask is 4 x 6 (height x width), the manifest says 4 x 7"
        );
    }

    #[test]
    fn corrupt_png_names_the_file() {
        let mut bytes = encode_mask_png(&sample(4, 6));
        bytes.truncate(bytes.len() / 2);
        let error = decode_mask_png(Path::new("runs/a/masks/000001.png"), &bytes, 4, 6).unwrap_err();
        assert!(error.to_string().starts_with("runs/a/masks/000001.png: not a readable PNG"), "{error}");
        let error = decode_mask_png(Path::new("x.png"), b"not a png at all", 4, 6).unwrap_err();
        assert!(error.to_string().starts_with("x.png: not a readable PNG"), "{error}");
    }
}
