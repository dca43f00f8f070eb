//! A labelled mask: one 8-bit object label per pixel, as SAM-Track writes them (0 is the
//! background), and the palette its PNGs use.

use crate::mask::Mask;
use crate::object_ids::ObjectIds;

/// One object label per pixel (0 background), row-major; written as an 8-bit palette PNG
/// whose index is the label ([`crate::encode_label_png`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelMask {
    height: usize,
    width: usize,
    labels: Vec<u8>,
}

impl LabelMask {
    /// An all-background mask.
    pub fn new(height: usize, width: usize) -> Self {
        Self { height, width, labels: vec![0; height * width] }
    }

    /// A mask whose pixel (`row`, `col`) has label `f(row, col)`.
    pub fn from_fn(height: usize, width: usize, mut f: impl FnMut(usize, usize) -> u8) -> Self {
        let labels = (0..height * width).map(|i| f(i / width, i % width)).collect();
        Self { height, width, labels }
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The labels, row-major.
    pub fn labels(&self) -> &[u8] {
        &self.labels
    }

    /// The label of pixel (`row`, `col`).
    ///
    /// # Panics
    /// If the pixel is outside the mask.
    #[track_caller]
    pub fn get(&self, row: usize, col: usize) -> u8 {
        assert!(row < self.height && col < self.width, "pixel ({row}, {col}) outside {} x {}", self.height, self.width);
        self.labels[row * self.width + col]
    }

    /// Sets the label of pixel (`row`, `col`).
    ///
    /// # Panics
    /// If the pixel is outside the mask.
    #[track_caller]
    pub fn set(&mut self, row: usize, col: usize, label: u8) {
        assert!(row < self.height && col < self.width, "pixel ({row}, {col}) outside {} x {}", self.height, self.width);
        self.labels[row * self.width + col] = label;
    }

    /// Sets label `label` on every foreground pixel of `mask`.
    ///
    /// # Panics
    /// If `mask` is not this mask's size.
    #[track_caller]
    pub fn paint(&mut self, mask: &Mask, label: u8) {
        assert_eq!((mask.height(), mask.width()), (self.height, self.width), "mask size");
        for (row, col) in mask.iter_ones() {
            self.labels[row * self.width + col] = label;
        }
    }

    /// The foreground as a reader sees it: pixels whose label is one of `ids`, or any
    /// non-zero label without ids.
    pub fn foreground(&self, ids: Option<&ObjectIds>) -> Mask {
        Mask::from_fn(self.height, self.width, |r, c| {
            let label = self.labels[r * self.width + c];
            match ids {
                Some(ids) => ids.contains(u16::from(label)),
                None => label != 0,
            }
        })
    }
}

/// SAM-Track's palette (the PASCAL VOC / DAVIS colour map): label 0 black, 1 dark red, 2 dark
/// green, 3 olive, ...; `count` RGB triplets.
pub fn sam_track_palette(count: usize) -> Vec<u8> {
    let mut palette = Vec::with_capacity(3 * count);
    for label in 0..count {
        let (mut r, mut g, mut b) = (0u8, 0u8, 0u8);
        let mut c = label;
        for bit in 0..8 {
            r |= ((c & 1) as u8) << (7 - bit);
            g |= (((c >> 1) & 1) as u8) << (7 - bit);
            b |= (((c >> 2) & 1) as u8) << (7 - bit);
            c >>= 3;
        }
        palette.extend_from_slice(&[r, g, b]);
    }
    palette
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_palette_is_sam_tracks() {
        assert_eq!(sam_track_palette(5), [0, 0, 0, 128, 0, 0, 0, 128, 0, 128, 128, 0, 0, 0, 128]);
    }

    #[test]
    fn foreground_honours_the_ids() {
        let labels = LabelMask::from_fn(2, 3, |r, c| (r * 3 + c) as u8);
        let ids = ObjectIds::new([1, 3]).unwrap();
        assert_eq!(labels.foreground(Some(&ids)), Mask::from_fn(2, 3, |r, c| matches!(r * 3 + c, 1 | 3)));
        assert_eq!(labels.foreground(None).count_ones(), 5);
    }
}
