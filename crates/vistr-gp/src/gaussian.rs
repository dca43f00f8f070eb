//! Gaussian residual models that are not Gaussian processes: the paper's
//! i.i.d. baseline and the phase-indexed Gaussian.
//!
//! Both are fitted from the same replications as the MVGP and hand out
//! one-step predictors behind the same [`crate::OneStepPredictor`] trait,
//! but neither conditions on the current cycle's earlier residuals: the
//! i.i.d. model has one `N(m̂_1, Σ̂_1)` for every frame, the phase-indexed
//! model a mean and a spread per frame (phase) of the cycle.

mod iid;
mod phased;

pub use iid::{IidGaussian, IidPredictor};
pub use phased::{PhaseIndexed, PhasePredictor, PhaseSettings};
