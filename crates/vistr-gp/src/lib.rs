#![doc = include_str!("../README.md")]
//!
//! # Items, in reading order
//!
//! Every public item has one path: the MVGP's at the crate root, the two
//! Gaussian models that are not processes under [`gaussian`].
//!
//! | concept | items |
//! | --- | --- |
//! | kernels `k` and the noise term `k' = k + σ² δ` | [`Kernel`], [`KernelFamily`], [`NoisyKernel`] |
//! | Cholesky with escalating, reported jitter | [`JitteredCholesky`], [`JitterPolicy`] |
//! | the matrix normal `MN(M, V, U)` | [`MatrixNormal`] |
//! | the time grid, length unification | [`TimeGrid`]; [`unify_lengths`], [`UnifySettings`], [`Unified`] |
//! | plain row-major values to and from faer matrices | [`mat_from_row_major`], [`RowMajor`] |
//! | replications centred on the prior mean | [`Centered`], [`MeanSource`] |
//! | profiled log-likelihood, gradient, scale convention | [`profiled_log_likelihood`], [`profiled_log_likelihood_with`], [`ProfiledLikelihood`], [`Hyperparameters`], [`LikelihoodMethod`] |
//! | maximum-likelihood fit (L-BFGS) | [`MvgpSettings`] → [`CheckedMvgpSettings`] → [`Mvgp`] |
//! | the fitted MVGP, or one of known parameters | [`Mvgp`], [`FitReport`], [`SigmaEstimate`], [`MvgpParameters`] |
//! | the one-step predictive interface | [`OneStepPredictor`], [`ResidualModel`], [`OneStepConfig`], [`Window`], [`MeanUncertainty`], [`Prediction`], [`FrameScore`], [`PredictorState`] |
//! | the MVGP's one-step predictor | [`MvgpPredictor`], [`WeightTable`] |
//! | the i.i.d. Gaussian baseline | [`gaussian::IidSettings`] → [`gaussian::CheckedIidSettings`] → [`gaussian::IidGaussian`], [`gaussian::IidPredictor`] |
//! | the phase-indexed Gaussian (mean and spread per frame) | [`gaussian::PhaseSettings`] → [`gaussian::CheckedPhaseSettings`] → [`gaussian::PhaseIndexed`], [`gaussian::PhasePredictor`] |
//! | NLL, log-VOL, χ² threshold | [`Metrics`], [`score_cycle`], [`chi2_threshold`] |
//! | errors | [`GpError`], [`Result`] |
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod cholesky;
mod data;
mod dense;
mod error;
mod fit;
pub mod gaussian;
mod grid;
mod kernel;
mod likelihood;
mod matrix_normal;
mod metrics;
mod model;
mod one_step;
mod predictive;
mod toeplitz;
mod unify;

pub use cholesky::{JitterPolicy, JitteredCholesky};
pub use data::{Centered, MeanSource};
pub use dense::{RowMajor, mat_from_row_major};
pub use error::{GpError, Result};
pub use fit::{CheckedMvgpSettings, MvgpSettings};
pub use grid::TimeGrid;
pub use kernel::{Kernel, KernelFamily, NoisyKernel};
pub use likelihood::{
    Hyperparameters, LikelihoodMethod, ProfiledLikelihood, profiled_log_likelihood, profiled_log_likelihood_with,
};
pub use matrix_normal::MatrixNormal;
pub use metrics::{Metrics, chi2_threshold, score_cycle};
pub use model::{FitReport, Mvgp, MvgpParameters, SigmaEstimate};
pub use one_step::{MvgpPredictor, WeightTable};
pub use predictive::{
    FrameScore, MeanUncertainty, OneStepConfig, OneStepPredictor, Prediction, PredictorState, ResidualModel, Window,
};
pub use unify::{Unified, UnifySettings, unify_lengths};
