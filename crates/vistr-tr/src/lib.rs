#![doc = include_str!("../README.md")]
//!
//! # Modules
//! - [`GramAccumulator`], [`ModeGrams`]: streaming mode Gram matrices of masks.
//! - [`MaskBasis`]: the mode-h and mode-w Tucker factors and frame projection.
//! - [`AlsSettings`], [`BilinearProblem`], [`AlsFit`]: the ALS loop, for one
//!   bilinear term ([`AlsSettings::solve`]) or R ([`AlsSettings::solve_terms`]).
//! - [`TrSettings`], [`Intercept`]: fit settings (R = [`TrSettings::terms`]);
//!   [`TrSettings::check`] gives [`CheckedTrSettings`], whose
//!   [`CheckedTrSettings::fit`] is the fitting pipeline.
//! - [`TensorRegression`], [`FitReport`]: the fitted model
//!   `â = sum_r B_h^r X B_w^r + b` and prediction.
//! - [`TensorRegression::save`], [`TensorRegression::load`]: model files.
//! - [`TrError`], [`StoredModelError`]: what can go wrong.
//! - [`SyntheticArm`]: a synthetic mask workload for benchmarks and examples.
#![warn(missing_docs)]

mod als;
mod basis;
mod error;
mod gram;
mod model;
mod runs;
mod settings;
mod store;
mod synthetic;

pub use als::{AlsFit, AlsSettings, AlsStart, BilinearProblem};
pub use basis::MaskBasis;
pub use error::{StoredModelError, TrError};
pub use gram::{GramAccumulator, ModeGrams};
pub use model::{FitReport, Intercept, TensorRegression};
pub use settings::{CheckedTrSettings, TrSettings, project_all};
pub use store::{MODEL_KIND, MODEL_VERSION};
pub use synthetic::SyntheticArm;

pub use vistr_tensor::ModeRank;
