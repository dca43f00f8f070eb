//! What an imported run's masks are stored as.
//!
//! Without object ids a mask is binary: every non-zero label is the robot. With them the
//! dataset keeps the tracker's labels (an 8-bit palette PNG per frame) and its manifest says
//! which are the robot, as SAM-Track's own output would: every reader then picks the robot by
//! the ids, a frame where none of them appears is told apart from an empty one, and the ids
//! can be changed later without importing again.

use std::path::Path;

use vistr_data::{DataError, LabelMask, Mask, MaskImage, ObjectIds};

use crate::png_mask::png_size;

/// A mask as the importer stores it: [`Mask`] (binary) or [`LabelMask`] (labels).
pub trait RecordedMask: MaskImage + Send + Sized {
    /// From PNG bytes (`path` names them in errors), checked to be `size` when given.
    ///
    /// # Errors
    /// A PNG that does not decode, of another size, or (labels) of colours or labels above 255.
    fn from_png(
        path: &Path,
        bytes: &[u8],
        size: Option<(usize, usize)>,
        ids: Option<&ObjectIds>,
    ) -> Result<Self, DataError>;

    /// From a label image's `labels` (row-major, `height` x `width`).
    ///
    /// # Errors
    /// (Labels) a label above 255.
    fn from_labels(height: usize, width: usize, labels: &[u16], ids: Option<&ObjectIds>) -> Result<Self, String>;

    /// Reads a mask PNG file of `height` x `width`.
    ///
    /// # Errors
    /// As [`RecordedMask::from_png`], or an unreadable file.
    fn read(path: &Path, height: usize, width: usize, ids: Option<&ObjectIds>) -> Result<Self, DataError> {
        let bytes = std::fs::read(path).map_err(|e| DataError::Io { path: path.to_path_buf(), source: e })?;
        Self::from_png(path, &bytes, Some((height, width)), ids)
    }
}

impl RecordedMask for Mask {
    fn from_png(
        path: &Path,
        bytes: &[u8],
        size: Option<(usize, usize)>,
        ids: Option<&ObjectIds>,
    ) -> Result<Self, DataError> {
        let (height, width) = match size {
            Some(size) => size,
            None => png_size(path, bytes)?,
        };
        vistr_data::decode_mask_png_labels(path, bytes, height, width, ids)
    }

    fn from_labels(height: usize, width: usize, labels: &[u16], ids: Option<&ObjectIds>) -> Result<Self, String> {
        let robot = |label: u16| ids.map_or(label != 0, |ids| ids.contains(label));
        Ok(Mask::from_fn(height, width, |row, col| robot(labels[row * width + col])))
    }
}

impl RecordedMask for LabelMask {
    fn from_png(
        path: &Path,
        bytes: &[u8],
        size: Option<(usize, usize)>,
        _: Option<&ObjectIds>,
    ) -> Result<Self, DataError> {
        let labels = vistr_data::decode_label_png(path, bytes)?;
        if let Some((height, width)) = size
            && (labels.height(), labels.width()) != (height, width)
        {
            return Err(DataError::Mask {
                path: path.to_path_buf(),
                message: format!(
                    "mask is {} x {}, the recording's first is {height} x {width}",
                    labels.height(),
                    labels.width()
                ),
            });
        }
        Ok(labels)
    }

    fn from_labels(height: usize, width: usize, labels: &[u16], _: Option<&ObjectIds>) -> Result<Self, String> {
        if let Some((k, label)) = labels.iter().enumerate().find(|(_, l)| **l > 255) {
            return Err(format!(
                "label {label} at row {}, column {} is above 255, the largest a stored label mask holds",
                k / width,
                k % width
            ));
        }
        Ok(LabelMask::from_fn(height, width, |row, col| labels[row * width + col] as u8))
    }
}
