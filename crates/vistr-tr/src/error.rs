//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong when fitting or applying a tensor regression.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TrError {
    /// A mask does not have the size the model or the first mask has.
    #[error("mask {index} is {got_height} x {got_width}, expected {height} x {width}")]
    MaskShape {
        /// The position of the mask in its sequence.
        index: usize,
        /// The expected height.
        height: usize,
        /// The expected width.
        width: usize,
        /// The mask's height.
        got_height: usize,
        /// The mask's width.
        got_width: usize,
    },
    /// The number of frames of angles does not match the number of masks.
    #[error("{masks} masks but {frames} frames of angles")]
    AngleCount {
        /// The number of masks.
        masks: usize,
        /// The number of frames of angles given.
        frames: usize,
    },
    /// Too few frames to identify the model.
    #[error("{got} frames are too few to fit {parameters} parameters; need at least {needed}")]
    TooFewFrames {
        /// The frames given.
        got: usize,
        /// The number of free parameters of the fit.
        parameters: usize,
        /// The minimum number of frames.
        needed: usize,
    },
    /// A target angle or a fitted value is not finite.
    #[error("{what} has a non-finite value at frame {frame}, joint {joint}")]
    NonFinite {
        /// What was being checked.
        what: &'static str,
        /// The frame.
        frame: usize,
        /// The joint.
        joint: usize,
    },
    /// Every mask is empty, so there is nothing to regress on.
    #[error("all {frames} masks are empty")]
    EmptyMasks {
        /// The number of frames.
        frames: usize,
    },
    /// A settings value is out of range.
    #[error("setting {name} = {value} is invalid: {reason}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// More bilinear terms than the compressed problem can identify.
    #[error(
        "setting terms = {terms} is invalid: must be at most min(Q, J x P) = {limit} \
         (Q = {rank_w}, J = {joints}, P = {rank_h}); lower terms or raise rank_w"
    )]
    TooManyTerms {
        /// The terms asked for (R).
        terms: usize,
        /// The largest R allowed.
        limit: usize,
        /// Q, the mode-w rank.
        rank_w: usize,
        /// J, the number of joints.
        joints: usize,
        /// P, the mode-h rank.
        rank_h: usize,
    },
    /// More bilinear terms than a fixed mode-w rank allows (`R <= Q`), refused
    /// by [`crate::TrSettings::check`] before any data is read.
    #[error(
        "setting terms = {terms} is invalid: must be at most the fixed mode-w rank Q = {rank_w}; \
         lower terms or raise rank_w"
    )]
    TermsAboveRankW {
        /// The terms asked for (R).
        terms: usize,
        /// The fixed mode-w rank Q.
        rank_w: usize,
    },
    /// A least-squares system of the ALS is singular.
    #[error(
        "the {step} normal equations ({size} x {size}) are singular at ALS iteration {iteration}; set a ridge > 0 \
         (AlsSettings::ridge)"
    )]
    Singular {
        /// Which update.
        step: &'static str,
        /// The system size.
        size: usize,
        /// The iteration.
        iteration: usize,
    },
    /// A model file's payload is inconsistent.
    #[error("model file {path}: {reason}")]
    CorruptModel {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: StoredModelError,
    },
    /// Reading or writing a model file failed.
    #[error(transparent)]
    Data(#[from] vistr_data::DataError),
    /// A tensor-algebra step failed.
    #[error(transparent)]
    Tensor(#[from] vistr_tensor::TensorError),
}

/// What disagrees in a stored model's payload (read back by
/// [`crate::TensorRegression::load`] or deserialized).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum StoredModelError {
    /// R is zero, or not the R of the fit report.
    #[error("{terms} bilinear terms, but the fit report says {reported}")]
    TermCount {
        /// The payload's R.
        terms: usize,
        /// The fit report's R.
        reported: usize,
    },
    /// The stacked `B_h^r` are not R J x H.
    #[error(
        "B_h is {rows} x {cols}, expected R J x H = {terms} * {joints} x {height} (R = {terms}, J = {joints} from b)"
    )]
    BhShape {
        /// Rows stored.
        rows: usize,
        /// Columns stored.
        cols: usize,
        /// R.
        terms: usize,
        /// J, the length of the intercept `b`.
        joints: usize,
        /// H, the mask height.
        height: usize,
    },
    /// The `B_w^r` are not R x W.
    #[error("B_w is {rows} x {cols}, expected R x W = {terms} x {width} (R = {terms})")]
    BwShape {
        /// Rows stored.
        rows: usize,
        /// Columns stored.
        cols: usize,
        /// R.
        terms: usize,
        /// W, the mask width.
        width: usize,
    },
    /// The compressed coefficients are not J x R P and R x Q.
    #[error(
        "C_h is {c_h_rows} x {c_h_cols} and C_w {c_w_rows} x {c_w_cols}, \
         expected J x R P = {joints} x {terms} * {rank_h} and R x Q = {terms} x {rank_w}"
    )]
    CoefficientShape {
        /// Rows of `C_h` stored.
        c_h_rows: usize,
        /// Columns of `C_h` stored.
        c_h_cols: usize,
        /// Rows of `C_w` stored.
        c_w_rows: usize,
        /// Columns of `C_w` stored.
        c_w_cols: usize,
        /// J.
        joints: usize,
        /// R.
        terms: usize,
        /// P, from the fit report.
        rank_h: usize,
        /// Q, from the fit report.
        rank_w: usize,
    },
    /// `B_h`, `B_w` or `b` holds a NaN or an infinity.
    #[error("non-finite coefficients")]
    NonFiniteCoefficients,
}
