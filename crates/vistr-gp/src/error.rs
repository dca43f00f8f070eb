//! The crate's one error type.

/// Everything that can go wrong in `vistr-gp` at run time. Every variant
/// carries the values it is about.
///
/// Programmer misuse (a matrix of the wrong shape passed where the shape is
/// documented) panics instead; see each function's `# Panics` section.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GpError {
    /// A setting is out of its allowed range.
    #[error("invalid setting `{name}`: {reason} (got {value})")]
    InvalidSetting {
        /// Name of the setting (the struct field, or the argument).
        name: &'static str,
        /// The offending value (a count as a float).
        value: f64,
        /// What the setting must satisfy.
        reason: &'static str,
    },
    /// Fewer replications than the model needs (none at all, or one where
    /// an empirical mean or a spread needs two).
    #[error("need at least {need} replications, got {got}")]
    TooFewReplications {
        /// Replications given.
        got: usize,
        /// Replications needed.
        need: usize,
    },
    /// Fewer frames than the model needs (per replication for the MVGP, in
    /// all for the i.i.d. model, reached by two replications for the
    /// phase-indexed model, in the prior mean of a known MVGP).
    #[error("need at least {need} frames, got {got}")]
    TooFewFrames {
        /// Frames given.
        got: usize,
        /// Frames needed.
        need: usize,
    },
    /// The replications (or the prior mean) have no joints (columns).
    #[error("the replications have no joints (columns)")]
    NoJoints,
    /// A replication has no frames at all.
    #[error("replication {replication} has no frames")]
    EmptyReplication {
        /// Its index among the replications given.
        replication: usize,
    },
    /// A replication has another shape than the first, where all must be on
    /// one grid.
    #[error(
        "replication {replication} is {}x{}, replication 0 is {}x{} (bring them onto one grid with unify_lengths)",
        got.0, got.1, expected.0, expected.1
    )]
    ReplicationShape {
        /// Its index among the replications given.
        replication: usize,
        /// `(frames, joints)` of replication 0.
        expected: (usize, usize),
        /// `(frames, joints)` of this one.
        got: (usize, usize),
    },
    /// A replication has another number of joints than the first (where
    /// lengths may differ).
    #[error("replication {replication} has {got} joints, replication 0 has {expected}")]
    ReplicationJoints {
        /// Its index among the replications given.
        replication: usize,
        /// Joints of replication 0.
        expected: usize,
        /// Joints of this one.
        got: usize,
    },
    /// A replication holds a NaN or an infinity.
    #[error("replication {replication} has the non-finite value {value} at frame {frame}, joint {joint}")]
    NonFiniteReplication {
        /// Its index among the replications given.
        replication: usize,
        /// The frame (row).
        frame: usize,
        /// The joint (column).
        joint: usize,
        /// The value.
        value: f64,
    },
    /// A matrix does not have the shape it must have to go with the others.
    #[error("{what} is {}x{}, expected {}x{}", got.0, got.1, expected.0, expected.1)]
    ShapeMismatch {
        /// Which matrix (e.g. "Sigma", "the prior mean").
        what: &'static str,
        /// `(rows, columns)` it must have.
        expected: (usize, usize),
        /// `(rows, columns)` it has.
        got: (usize, usize),
    },
    /// A row-major slice holds another number of values than its matrix.
    #[error("{got} row-major values given for a {rows}x{cols} matrix, which needs {}", rows.saturating_mul(*cols))]
    RowMajorLength {
        /// Rows of the matrix.
        rows: usize,
        /// Columns of the matrix.
        cols: usize,
        /// Values given.
        got: usize,
    },
    /// Truncating the replications to the shortest would cut more of one
    /// of them than [`crate::UnifySettings::max_dropped_fraction`] allows.
    #[error(
        "replication {replication} has {frames} frames but the shortest has {shortest}: truncating would drop {} frames, more than {max_dropped_fraction} of it",
        frames - shortest
    )]
    TooMuchTruncation {
        /// Its index among the replications given.
        replication: usize,
        /// Its frames.
        frames: usize,
        /// Frames of the shortest replication.
        shortest: usize,
        /// The largest fraction that may be cut.
        max_dropped_fraction: f64,
    },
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
    /// The optimiser (argmin) failed for a reason of its own. A failure of
    /// the likelihood it evaluated is returned as that failure instead.
    #[error("optimiser failed: {message}")]
    Optimiser {
        /// argmin's message.
        message: String,
    },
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
    /// A [`crate::PredictorState`] that cannot be the predictor's it is
    /// restored into (a history of another size, a frame past the horizon,
    /// more frames observed than passed).
    #[error(
        "a predictor state at frame {frame} ({observed} observed) with {history} history values does not fit a predictor {}with {expected_history} history values",
        horizon.map_or_else(String::new, |h| format!("of horizon {h} "))
    )]
    StateMismatch {
        /// The state's frame.
        frame: usize,
        /// The state's count of consecutive observed frames.
        observed: usize,
        /// The state's number of history values.
        history: usize,
        /// The predictor's horizon (`None`: it has none).
        horizon: Option<usize>,
        /// The predictor's number of history values.
        expected_history: usize,
    },
}

/// `Result` with [`GpError`].
pub type Result<T, E = GpError> = std::result::Result<T, E>;
