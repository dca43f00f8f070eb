//! Gaussian residual models that are not Gaussian processes: the paper's
//! i.i.d. baseline and the phase-indexed Gaussian.
//!
//! Both are fitted like the MVGP (settings, [`IidSettings::check`] or
//! [`PhaseSettings::check`], then `fit` on plain replications) and hand out
//! one-step predictors with the same `one_step(&OneStepConfig)`, behind the
//! same [`crate::OneStepPredictor`] trait, but neither conditions on the current cycle's earlier residuals: the
//! i.i.d. model has one `N(m̂_1, Σ̂_1)` for every frame, the phase-indexed
//! model a mean and a spread per frame (phase) of the cycle.

mod iid;
mod phased;

pub use iid::{CheckedIidSettings, IidGaussian, IidPredictor, IidSettings};
pub use phased::{CheckedPhaseSettings, PhaseIndexed, PhasePredictor, PhaseSettings};
