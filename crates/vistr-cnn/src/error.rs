//! Errors of the CNN baseline.

/// What went wrong while training, running or loading the CNN.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CnnError {
    /// A setting is out of its range.
    #[error("invalid setting `{name}`: {message}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The training data does not fit together.
    #[error("invalid training data: {0}")]
    InvalidData(String),
    /// A mask of another size than the network was trained on.
    #[error("mask is {found_height} x {found_width}, the network was trained on {height} x {width}")]
    MaskSize {
        /// Trained height.
        height: usize,
        /// Trained width.
        width: usize,
        /// Given height.
        found_height: usize,
        /// Given width.
        found_width: usize,
    },
    /// Training diverged (a non-finite loss).
    #[error("training diverged at epoch {epoch}: the loss is {loss}")]
    Diverged {
        /// The epoch (0-based).
        epoch: usize,
        /// The loss value.
        loss: f32,
    },
    /// A stored network does not describe a valid one.
    #[error("invalid stored network: {0}")]
    InvalidModel(String),
    /// The tensor library failed.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
}

/// Shorthand for results of this crate.
pub type Result<T, E = CnnError> = std::result::Result<T, E>;
