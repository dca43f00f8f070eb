//! The crate's error type.

use std::path::PathBuf;

use thiserror::Error;

/// What can go wrong when fitting, saving, loading or running a detector.
///
/// Bad *frames* are not errors: a stream reports them as degraded and carries
/// on (see [`crate::Degradation`]).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DetectError {
    /// The training data cannot be used; the message names the run.
    #[error("{0}")]
    InvalidData(String),
    /// A setting is out of range.
    #[error("setting {name} = {value}: {reason}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// Why it is refused.
        reason: &'static str,
    },
    /// The state estimator failed.
    #[error("state estimator: {0}")]
    Estimator(#[from] vistr_tr::TrError),
    /// The CNN estimator failed.
    #[error("CNN estimator: {0}")]
    Cnn(String),
    /// The residual model failed.
    #[error("residual model: {0}")]
    Residuals(#[from] vistr_gp::GpError),
    /// Reading or writing a model file failed.
    #[error(transparent)]
    Data(#[from] vistr_data::DataError),
    /// A model file decoded but its parts disagree.
    #[error("{path}: not a usable detector: {reason}")]
    CorruptModel {
        /// The file.
        path: PathBuf,
        /// What disagrees.
        reason: String,
    },
    /// A model file written by an older (or newer) build, whose parts this build does not read.
    #[error(
        "{path}: a detector of model version {version}; this build (vistr-detect {}) reads version {reads}: refit it with this build (`vistr fit`)",
        env!("CARGO_PKG_VERSION")
    )]
    ModelVersion {
        /// The file.
        path: PathBuf,
        /// The version it holds.
        version: u32,
        /// The version this build reads.
        reads: u32,
    },
    /// A stream checkpoint was taken on another model than the one it is resumed on.
    #[error("the checkpoint was taken on another model ({checkpoint}) than this detector ({model})")]
    CheckpointOfAnotherModel {
        /// The model the checkpoint was taken on.
        checkpoint: crate::fingerprint::ModelFingerprint,
        /// The detector it was to be resumed on.
        model: crate::fingerprint::ModelFingerprint,
    },
    /// A stream checkpoint decoded but does not fit its model.
    #[error("the checkpoint does not fit its model: {0}")]
    Checkpoint(String),
}

/// `Result` with [`DetectError`].
pub type Result<T, E = DetectError> = std::result::Result<T, E>;
