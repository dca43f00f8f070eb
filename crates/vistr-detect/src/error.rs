//! The crate's error types: what is refused in the settings, in the fit data,
//! in a model file or a checkpoint, and what fails below.

use std::path::PathBuf;

use thiserror::Error;

/// What can go wrong when fitting, saving, loading or running a detector.
///
/// Bad *frames* are not errors: a stream reports them as degraded and carries
/// on (see [`crate::Degradation`]).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DetectError {
    /// The settings are refused (before any data is read).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The fit data cannot be used.
    #[error(transparent)]
    FitData(#[from] FitDataError),
    /// The state estimator failed.
    #[error("state estimator: {0}")]
    Estimator(#[from] vistr_tr::TrError),
    /// The CNN estimator failed.
    #[cfg(feature = "cnn")]
    #[error("CNN estimator: {0}")]
    Cnn(#[from] vistr_cnn::CnnError),
    /// An estimator gave another number of angles than the cell has joints.
    #[error("the estimator gave {got} angles for {joints} joints")]
    EstimateLength {
        /// Angles given.
        got: usize,
        /// The cell's joints.
        joints: usize,
    },
    /// The residual model failed.
    #[error("residual model: {0}")]
    Residuals(#[from] vistr_gp::GpError),
    /// One cross-fit fold's estimator fit failed.
    #[error("cross-fit fold without run(s) {}: {source}", without.join(", "))]
    Fold {
        /// The runs the fold left out.
        without: Vec<String>,
        /// Why its fit failed.
        source: Box<DetectError>,
    },
    /// The bootstrap's refits failed on too many simulated draws.
    #[error("the bootstrap's residual model failed on {failures} of {draws} draws: {}", first.as_ref().map_or_else(|| "unknown".to_string(), |e| e.to_string()))]
    Bootstrap {
        /// Draws whose refit failed.
        failures: usize,
        /// Draws made.
        draws: usize,
        /// The first failure.
        first: Option<Box<DetectError>>,
    },
    /// Reading or writing a model file failed.
    #[error(transparent)]
    Data(#[from] vistr_data::DataError),
    /// A detector's parts disagree with each other.
    #[error("the detector's parts disagree: {0}")]
    Parts(Inconsistency),
    /// A model file decoded but is not a usable detector (its parts disagree).
    #[error("{path}: not a usable detector: {source}")]
    CorruptModel {
        /// The file.
        path: PathBuf,
        /// Why it is not.
        source: Box<DetectError>,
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
    Checkpoint(Inconsistency),
}

/// `Result` with [`DetectError`].
pub type Result<T, E = DetectError> = std::result::Result<T, E>;

/// A setting refused by [`crate::DetectorSettings::check`] or a part's own
/// `check`, with the offending value.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum SettingsError {
    /// A number outside its range.
    #[error("setting {name} = {value}: {reason}")]
    OutOfRange {
        /// The setting, as its field is spelled.
        name: &'static str,
        /// Its value (counts are exact).
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// The residual model's fit settings.
    #[error("residual model settings: {0}")]
    Residuals(vistr_gp::GpError),
    /// The mask clean-up's.
    #[error("mask clean-up: {0}")]
    Cleanup(#[from] vistr_data::EvenMedianWindow),
    /// [`crate::ThresholdRule::Bootstrap`] asked of [`crate::Threshold::choose`]: the
    /// bootstrap threshold comes from the fit.
    #[error("the bootstrap threshold comes from the fit (DetectorSettings::fit)")]
    BootstrapOutsideFit,
}

impl SettingsError {
    /// `name = value` refused because it must satisfy `reason`.
    pub(crate) fn out_of_range(name: &'static str, value: impl Into<f64>, reason: &'static str) -> Self {
        Self::OutOfRange { name, value: value.into(), reason }
    }
}

/// Fit data that cannot be used, with the values that show why.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum FitDataError {
    /// Fewer items than a step needs.
    #[error("{what}: at least {need} needed, got {got}")]
    TooFew {
        /// What is counted, and for what.
        what: &'static str,
        /// The least that works.
        need: usize,
        /// What there is.
        got: usize,
    },
    /// A fit run without frames.
    #[error("fit run {run} has no frames")]
    EmptyRun {
        /// The run.
        run: String,
    },
    /// A fit run whose reported angles do not cover its masks.
    #[error("fit run {run}: {masks} masks but {values} angle values for {joints} joints")]
    AnglesPerMask {
        /// The run.
        run: String,
        /// Its masks.
        masks: usize,
        /// Its angle values.
        values: usize,
        /// The cell's joints.
        joints: usize,
    },
    /// A mask of another size than the cell's.
    #[error("fit run {run}, frame {frame}: the mask is {} x {}, the cell's are {} x {}", got.0, got.1, cell.0, cell.1)]
    MaskSize {
        /// The run.
        run: String,
        /// The frame.
        frame: usize,
        /// Its height and width.
        got: (usize, usize),
        /// The cell's.
        cell: (usize, usize),
    },
    /// Precomputed estimates that do not match the fit runs frame for frame.
    #[error("the fitted estimates do not match the fit runs")]
    EstimatesDoNotMatchRuns,
    /// Cycles of different shapes where one shape is needed.
    #[error("{what}: the cycles need frames and the same number of joints")]
    Ragged {
        /// Which step.
        what: &'static str,
    },
    /// A value that must be finite is not.
    #[error("{what} is not finite")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
    /// A matrix that must be positive definite is not.
    #[error("{what} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
    },
    /// An eigendecomposition did not converge.
    #[error("the eigendecomposition of {what} did not converge")]
    NoEigendecomposition {
        /// Which matrix.
        what: &'static str,
    },
    /// No pixel is foreground in nearly every fit frame.
    #[error("no pixel is foreground in nearly every fit frame: the camera template has no static region")]
    NoStaticRegion,
    /// Fit runs that cannot be brought onto one grid.
    #[error("fit runs of different lengths: {0}")]
    Lengths(vistr_gp::GpError),
}

/// Parts of a model file or a checkpoint that disagree with each other.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum Inconsistency {
    /// A count that differs from the one another part implies.
    #[error("{what}: {got}, expected {expected}")]
    Count {
        /// What is counted, in which part.
        what: &'static str,
        /// The count found.
        got: usize,
        /// The count the other parts imply.
        expected: usize,
    },
    /// A mask size that differs from the cell's.
    #[error("{what} takes {} x {} masks, the cell's are {} x {}", got.0, got.1, expected.0, expected.1)]
    MaskSize {
        /// Which part.
        what: &'static str,
        /// Its height and width.
        got: (usize, usize),
        /// The cell's.
        expected: (usize, usize),
    },
    /// A stored value that must be finite (or positive) is not.
    #[error("{what} is not finite and positive")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
    /// A stored setting out of its range.
    #[error("{0}")]
    Setting(#[from] SettingsError),
    /// A residual model's part (or its predictor's saved state) refused by vistr-gp.
    #[error("residual model: {0}")]
    Residuals(vistr_gp::GpError),
    /// Parts that do not go together.
    #[error("{0}")]
    Mismatch(&'static str),
}
