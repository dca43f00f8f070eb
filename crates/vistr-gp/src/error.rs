//! The crate's one error type.

/// Everything that can go wrong in `vistr-gp` at run time.
///
/// Programmer misuse (a matrix of the wrong shape passed where the shape is
/// documented) panics instead; see each function's `# Panics` section.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GpError {
    /// A setting is out of its allowed range.
    #[error("invalid setting `{name}`: {reason} (got {value})")]
    InvalidSetting {
        /// Name of the setting (the struct field).
        name: &'static str,
        /// What the setting must satisfy.
        reason: &'static str,
        /// The offending value, formatted.
        value: String,
    },
    /// The training data cannot be used as given.
    #[error("invalid data: {0}")]
    InvalidData(String),
    /// A matrix that must be positive definite stayed indefinite even after
    /// the largest allowed jitter was added to its diagonal.
    #[error(
        "{what} ({dim}x{dim}) is not positive definite: Cholesky failed at pivot {pivot} even with jitter {jitter:e} added to the diagonal"
    )]
    NotPositiveDefinite {
        /// Which matrix (e.g. "K'", "Sigma").
        what: &'static str,
        /// Its dimension.
        dim: usize,
        /// Index of the failing pivot in the last attempt.
        pivot: usize,
        /// The last (largest) jitter tried.
        jitter: f64,
    },
    /// A value that must be finite was not (NaN or infinite).
    #[error("non-finite value in {what}: {value}")]
    NonFinite {
        /// Where the value was found.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// The optimiser failed before producing any usable point.
    #[error("optimiser failed: {0}")]
    Optimiser(String),
    /// A one-step predictor was asked about a frame past the end of its grid.
    #[error("frame {frame} is past the predictor's horizon of {horizon} frames")]
    FrameOutOfRange {
        /// The frame asked for (0-based).
        frame: usize,
        /// Number of frames the predictor covers.
        horizon: usize,
    },
    /// A residual of the wrong length was passed to a predictor.
    #[error("residual has {got} components, the model has {expected} joints")]
    DimensionMismatch {
        /// Number of joints of the model.
        expected: usize,
        /// Length of the residual passed.
        got: usize,
    },
}

/// `Result` with [`GpError`].
pub type Result<T, E = GpError> = std::result::Result<T, E>;
