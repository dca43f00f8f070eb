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
}

/// `Result` with [`DetectError`].
pub type Result<T, E = DetectError> = std::result::Result<T, E>;
