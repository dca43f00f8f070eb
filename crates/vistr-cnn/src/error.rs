//! Errors of the CNN baseline.

/// What went wrong while training, running or loading the CNN.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CnnError {
    /// A setting is out of its range (refused by [`crate::CnnSettings::check`]
    /// before any data is read).
    #[error("invalid setting `{name}` = {value}: {reason}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A training frame of another size than the first.
    #[error(
        "invalid training data: frame {frame} is {height} x {width}, earlier frames {first_height} x {first_width}"
    )]
    FrameSize {
        /// The frame (0-based, before `frame_stride` is applied).
        frame: usize,
        /// Its height.
        height: usize,
        /// Its width.
        width: usize,
        /// The first frame's height.
        first_height: usize,
        /// The first frame's width.
        first_width: usize,
    },
    /// A training frame whose angles are not all finite.
    #[error("invalid training data: frame {frame}: expected {joints} finite angles, got {angles:?}")]
    FrameAngles {
        /// The frame (0-based, before `frame_stride` is applied).
        frame: usize,
        /// The number of joints asked for.
        joints: usize,
        /// The angles given.
        angles: Vec<f64>,
    },
    /// Another number of training masks than of frames of angles.
    #[error("invalid training data: {masks} masks but {frames} frames of angles")]
    FrameCount {
        /// The number of masks.
        masks: usize,
        /// The number of frames of angles.
        frames: usize,
    },
    /// No training frames at all.
    #[error("invalid training data: no training frames")]
    NoFrames,
    /// Too few frames to hold out a validation share and train on the rest.
    #[error(
        "invalid training data: {frames} frames are too few for a training/validation split \
         (validation share {validation_share})"
    )]
    TooFewFrames {
        /// The frames kept (after `frame_stride`).
        frames: usize,
        /// The validation share.
        validation_share: f64,
    },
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
    InvalidModel(#[from] StoredModelError),
    /// The tensor library failed.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
}

/// What is wrong with a stored network (a model file's payload, or the
/// parameters handed to it).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum StoredModelError {
    /// Another number of parameter tensors than the network has.
    #[error("{found} parameter tensors, expected {expected}")]
    ParameterCount {
        /// Tensors stored.
        found: usize,
        /// Tensors of the network.
        expected: usize,
    },
    /// A parameter tensor of another shape than the network's, or whose
    /// values do not fill its shape.
    #[error("parameter {index} has shape {shape:?} ({values} values), expected {expected:?}")]
    ParameterShape {
        /// The parameter's position.
        index: usize,
        /// Its stored shape.
        shape: Vec<usize>,
        /// Its stored number of values.
        values: usize,
        /// The network's shape for it.
        expected: Vec<usize>,
    },
    /// A parameter tensor holds a NaN or an infinity.
    #[error("parameter {index} holds non-finite values")]
    NonFiniteParameter {
        /// The parameter's position.
        index: usize,
    },
    /// The mask size or the downsampling factor is zero.
    #[error("empty input size (masks {height} x {width}, downsample {downsample})")]
    EmptyInput {
        /// The mask height.
        height: usize,
        /// The mask width.
        width: usize,
        /// The downsampling factor.
        downsample: usize,
    },
    /// The target standardizer is not of the joint count.
    #[error("standardizer of {means} means and {scales} scales does not match the joint count {joints}")]
    StandardizerJoints {
        /// The joint count.
        joints: usize,
        /// Means stored.
        means: usize,
        /// Scales stored.
        scales: usize,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = CnnError> = std::result::Result<T, E>;
