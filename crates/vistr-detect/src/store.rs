//! Saving and loading a detector: one model file (`vistr_data::model_file`)
//! holds everything needed to detect.

use std::path::Path;

use vistr_data::model_file;

use crate::detector::{Detector, DetectorParts};
use crate::error::{DetectError, Result};

/// The model kind recorded in the file.
pub const MODEL_KIND: &str = "vistr-detect/detector";
/// The payload version (2: the detector records its `Accumulation`; 3: and
/// its phase template; 4: and its mask clean-up and image channel; 5: the
/// bootstrap threshold and its summary; 6: the camera template; 7: one phase source,
/// from vision or by frame count, instead of both; 8: the cell's mask object ids).
pub const MODEL_VERSION: u32 = 8;

impl Detector {
    /// Saves the detector (a temporary file renamed into place, so a failed
    /// write leaves any old file as it was).
    ///
    /// # Errors
    /// [`DetectError::Data`] if the write fails.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        Ok(model_file::save(path, MODEL_KIND, MODEL_VERSION, self.parts())?)
    }

    /// Loads a detector saved by [`Detector::save`].
    ///
    /// # Errors
    /// [`DetectError::Data`] for a missing, damaged or foreign file;
    /// [`DetectError::ModelVersion`] for a detector saved by a build of another model
    /// version (it says to refit); [`DetectError::CorruptModel`] if its parts disagree.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        if let (kind, version) = model_file::peek(path)?
            && kind == MODEL_KIND
            && version != MODEL_VERSION
        {
            return Err(DetectError::ModelVersion { path: path.to_path_buf(), version, reads: MODEL_VERSION });
        }
        let parts: DetectorParts = model_file::load(path, MODEL_KIND, MODEL_VERSION)?;
        Self::from_parts(parts).map_err(|e| DetectError::CorruptModel { path: path.to_path_buf(), source: Box::new(e) })
    }
}
