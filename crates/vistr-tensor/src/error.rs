//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in `vistr-tensor`.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum TensorError {
    /// The data length does not match the product of the shape.
    #[error("tensor of shape {shape:?} needs {expected} elements, got {got}")]
    DataLength {
        /// The requested shape.
        shape: Vec<usize>,
        /// The product of the shape.
        expected: usize,
        /// The length of the data given.
        got: usize,
    },
    /// A Tucker rank list has the wrong number of entries.
    #[error("Tucker ranks must have one entry per mode ({order}), got {got}")]
    RankCount {
        /// The order of the tensor.
        order: usize,
        /// The number of ranks given.
        got: usize,
    },
    /// A Tucker rank is zero or larger than the mode size.
    #[error("Tucker rank of mode {mode} must be in [1, {size}], got {rank}")]
    RankOutOfRange {
        /// The mode.
        mode: usize,
        /// The mode size.
        size: usize,
        /// The rank requested.
        rank: usize,
    },
    /// The energy share is not in (0, 1].
    #[error("energy share must be in (0, 1], got {0}")]
    EnergyShare(f64),
    /// The tensor contains a NaN or an infinity.
    #[error("tensor contains a non-finite value at flat index {index}")]
    NonFinite {
        /// The flat (row-major) index of the first offending element.
        index: usize,
    },
    /// An SVD or eigendecomposition did not converge.
    #[error("{what} did not converge (mode {mode})")]
    NoConvergence {
        /// Which decomposition failed.
        what: &'static str,
        /// The mode being decomposed.
        mode: usize,
    },
}
