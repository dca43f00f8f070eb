#![doc = include_str!("../README.md")]
//!
//! # Modules, in reading order
//!
//! | concept | module |
//! | --- | --- |
//! | kernels `k` and the noise term `k' = k + σ² δ` | [`kernel`] |
//! | Cholesky with escalating, reported jitter | [`cholesky`] |
//! | the matrix normal `MN(M, V, U)` | [`matrix_normal`] |
//! | the time grid, length unification | [`grid`], [`unify`] |
//! | plain row-major values to and from faer matrices | [`dense`] |
//! | replications centred on the prior mean | [`data`] |
//! | Levinson–Durbin for the Toeplitz `K'` (private) | `toeplitz` |
//! | profiled log-likelihood, gradient, scale convention | [`likelihood`] |
//! | maximum-likelihood fit (L-BFGS) | [`fit`] |
//! | the fitted MVGP | [`model`] |
//! | the one-step predictive interface | [`predictive`] |
//! | the MVGP's one-step predictor | [`one_step`] |
//! | the i.i.d. Gaussian baseline | [`iid`] |
//! | the phase-indexed Gaussian (mean and spread per frame) | [`phased`] |
//! | NLL, log-VOL, χ² threshold | [`metrics`] |
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod cholesky;
pub mod data;
pub mod dense;
pub mod error;
pub mod fit;
pub mod grid;
pub mod iid;
pub mod kernel;
pub mod likelihood;
pub mod matrix_normal;
pub mod metrics;
pub mod model;
pub mod one_step;
pub mod phased;
pub mod predictive;
mod toeplitz;
pub mod unify;

pub use cholesky::{JitterPolicy, JitteredCholesky};
pub use data::{Centered, MeanSource};
pub use dense::{RowMajor, mat_from_row_major};
pub use error::{GpError, Result};
pub use fit::{CheckedMvgpSettings, MvgpSettings};
pub use grid::TimeGrid;
pub use iid::{IidGaussian, IidPredictor};
pub use kernel::{Kernel, KernelFamily, NoisyKernel};
pub use likelihood::{
    Hyperparameters, LikelihoodMethod, ProfiledLikelihood, profiled_log_likelihood, profiled_log_likelihood_with,
};
pub use matrix_normal::MatrixNormal;
pub use metrics::{Metrics, chi2_threshold, score_cycle};
pub use model::{FitReport, Mvgp, SigmaEstimate};
pub use one_step::{MvgpPredictor, WeightTable};
pub use phased::{PhaseIndexed, PhasePredictor, PhaseSettings};
pub use predictive::{
    FrameScore, MeanUncertainty, OneStepConfig, OneStepPredictor, Prediction, PredictorState, ResidualModel, Window,
};
pub use unify::{Unified, UnifySettings, unify_lengths};
