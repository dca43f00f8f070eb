//! Higher-order orthogonal iteration (alternating least squares for Tucker).

use super::hosvd::{hosvd_factors, leading_columns};
use super::{Tucker, implied_error, project};
use crate::rank::ModeRank;
use crate::subspace::left_singular;
use crate::{Tensor, TensorError};

/// Settings of [`Tucker::hooi`].
#[derive(Clone, Debug, PartialEq)]
pub struct HooiSettings {
    /// The rank rule of each mode; energy rules are resolved on the HOSVD that
    /// starts the iteration.
    pub ranks: Vec<ModeRank>,
    /// The largest number of sweeps over the modes.
    pub max_iter: usize,
    /// Stop when the relative reconstruction error changes by less than this
    /// between two sweeps (TensorLy's test).
    pub tol: f64,
}

impl HooiSettings {
    /// The given ranks, at most 100 sweeps, tolerance 1e-8 (TensorLy's defaults).
    pub fn new(ranks: Vec<ModeRank>) -> Self {
        Self { ranks, max_iter: 100, tol: 1e-8 }
    }
}

impl Tucker {
    /// HOOI (De Lathauwer, De Moor and Vandewalle 2000), started from the
    /// truncated HOSVD: each sweep replaces `U_n` by the leading `R_n` left
    /// singular vectors of `(X x_{m != n} U_m^T)_(n)`. This is the algorithm of
    /// TensorLy's `tucker(init="svd")`, with the same stopping rule.
    ///
    /// # Errors
    /// As [`Tucker::hosvd`].
    pub fn hooi(x: &Tensor<f64>, settings: &HooiSettings) -> Result<Self, TensorError> {
        let mut factors = hosvd_factors(x, &settings.ranks)?;
        let ranks: Vec<usize> = factors.iter().map(faer::Mat::ncols).collect();
        let norm_x = x.frobenius_norm();
        let mut errors = Vec::new();
        let mut core = project(x, &factors, None);
        for sweep in 0..settings.max_iter {
            for mode in 0..x.order() {
                let partial = project(x, &factors, Some(mode));
                let (u, _) = left_singular(partial.unfold(mode).as_ref(), mode)?;
                factors[mode] = leading_columns(&u, ranks[mode], x.shape()[mode]);
            }
            core = project(x, &factors, None);
            errors.push(implied_error(norm_x, &core));
            if sweep > 0 && (errors[sweep - 1] - errors[sweep]).abs() < settings.tol {
                break;
            }
        }
        Ok(Self { core, factors, iterations: errors.len(), relative_errors: errors })
    }
}
