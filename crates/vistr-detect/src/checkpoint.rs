//! Checkpoints of a stream: its whole state, saved so that it can be resumed exactly, in
//! another process or on another machine, on the same model.
//!
//! A checkpoint is a model-file container (`vistr_data::model_file`) of kind
//! [`STREAM_KIND`] at version [`STREAM_VERSION`], checksummed like a model file, whose
//! payload holds the fingerprint of the model the stream ran on, the residual predictor's
//! state and everything else the stream remembers between frames (the accumulator, the
//! phase or cycle tracker with its recent frames, the camera's registration, the clean-up's
//! recent masks, the image channel's accumulator, counters and the last timestamp).
//! Resuming it on another model is refused: the state would be meaningless there.

use std::path::Path;

use serde::{Deserialize, Serialize};
use vistr_data::model_file;
use vistr_gp::PredictorState;

use crate::detector::Detector;
use crate::error::{DetectError, Result};
use crate::fingerprint::ModelFingerprint;
use crate::stream::{DetectorStream, StreamState};

/// The kind recorded in a checkpoint.
pub const STREAM_KIND: &str = "vistr-detect/stream";
/// The checkpoint payload's version.
pub const STREAM_VERSION: u32 = 1;

/// The payload.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    model: ModelFingerprint,
    predictor: Option<PredictorState>,
    state: StreamState,
}

/// How a checkpoint given as bytes is named in errors.
const IN_MEMORY: &str = "<checkpoint>";

impl DetectorStream {
    /// The stream's whole state, as the bytes of a checkpoint bound to its model.
    ///
    /// # Errors
    /// [`DetectError::Data`] if the state does not encode (it always does).
    pub fn checkpoint(&self) -> Result<Vec<u8>> {
        let (predictor, state) = self.saved();
        let payload = CheckpointRef { model: self.detector().fingerprint()?, predictor: predictor.state(), state };
        Ok(model_file::to_bytes(STREAM_KIND, STREAM_VERSION, &payload)?)
    }

    /// Continues a stream from [`DetectorStream::checkpoint`]'s bytes: every later report
    /// is the one the checkpointed stream would have made.
    ///
    /// # Errors
    /// [`DetectError::Data`] for bytes that are not a checkpoint of this version (truncated,
    /// damaged, of another kind); [`DetectError::CheckpointOfAnotherModel`] if it was taken
    /// on another model; [`DetectError::Checkpoint`] if its state does not fit the model.
    pub fn resume(detector: &Detector, bytes: &[u8]) -> Result<Self> {
        Self::resume_from(detector, bytes, Path::new(IN_MEMORY))
    }

    /// Writes [`DetectorStream::checkpoint`] to `path` (a temporary file renamed into
    /// place: a failed write leaves the old checkpoint as it was).
    ///
    /// # Errors
    /// As [`DetectorStream::checkpoint`]; [`DetectError::Data`] if the write fails.
    pub fn save_checkpoint(&self, path: impl AsRef<Path>) -> Result<()> {
        Ok(model_file::write_atomically(path.as_ref(), &self.checkpoint()?)?)
    }

    /// Resumes a stream from a checkpoint file written by [`DetectorStream::save_checkpoint`].
    ///
    /// # Errors
    /// As [`DetectorStream::resume`], naming the file; [`DetectError::Data`] if it cannot be read.
    pub fn load_checkpoint(detector: &Detector, path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| vistr_data::DataError::Io { path: path.into(), source })?;
        Self::resume_from(detector, &bytes, path)
    }

    fn resume_from(detector: &Detector, bytes: &[u8], origin: &Path) -> Result<Self> {
        let saved: Checkpoint = model_file::from_bytes(origin, bytes, STREAM_KIND, STREAM_VERSION)?;
        let model = detector.fingerprint()?;
        if saved.model != model {
            return Err(DetectError::CheckpointOfAnotherModel { checkpoint: saved.model, model });
        }
        let mut predictor = detector.fitted().predictor.clone();
        predictor.restore(saved.predictor)?;
        Ok(Self::from_saved(detector.clone(), predictor, saved.state))
    }
}

/// [`Checkpoint`] by reference, to encode without copying the state.
#[derive(Serialize)]
struct CheckpointRef<'a> {
    model: ModelFingerprint,
    predictor: Option<PredictorState>,
    state: &'a StreamState,
}
