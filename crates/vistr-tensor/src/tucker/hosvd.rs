//! The truncated higher-order SVD.

use faer::Mat;

use super::{Tucker, project};
use crate::rank::{ModeRank, check_count};
use crate::subspace::left_singular;
use crate::{Tensor, TensorError};

impl Tucker {
    /// The truncated HOSVD (De Lathauwer et al. 2000): `U_n` holds the leading
    /// `R_n` left singular vectors of the mode-n unfolding, and the core is the
    /// projection of `x` onto them. Ranks are resolved per mode by `ranks`
    /// (energy rules on the squared singular values of the unfolding).
    ///
    /// # Errors
    /// A bad rank rule ([`TensorError::RankCount`], [`TensorError::RankOutOfRange`],
    /// [`TensorError::EnergyShare`]), a non-finite element
    /// ([`TensorError::NonFinite`]) or a failed SVD.
    pub fn hosvd(x: &Tensor<f64>, ranks: &[ModeRank]) -> Result<Self, TensorError> {
        let factors = hosvd_factors(x, ranks)?;
        let core = project(x, &factors, None);
        Ok(Self { core, factors, iterations: 0, relative_errors: Vec::new() })
    }
}

/// The truncated HOSVD factors of every mode.
pub(super) fn hosvd_factors(x: &Tensor<f64>, ranks: &[ModeRank]) -> Result<Vec<Mat<f64>>, TensorError> {
    check_count(ranks, x.order())?;
    x.check_finite()?;
    (0..x.order())
        .map(|mode| {
            let (u, s) = left_singular(x.unfold(mode).as_ref(), mode)?;
            let energies: Vec<f64> = s.iter().map(|v| v * v).collect();
            let size = x.shape()[mode];
            let rank = ranks[mode].resolve(mode, size, &energies)?;
            Ok(leading_columns(&u, rank, size))
        })
        .collect()
}

/// The first `rank` columns of `u`. When the unfolding has fewer columns than
/// rows (`rank` beyond the SVD's width), the basis is completed to `rank`
/// orthonormal columns from the thin QR of `[U I]`.
pub(super) fn leading_columns(u: &Mat<f64>, rank: usize, size: usize) -> Mat<f64> {
    if rank <= u.ncols() {
        return u.subcols(0, rank).to_owned();
    }
    let mut padded = Mat::<f64>::zeros(size, u.ncols() + size);
    padded.subcols_mut(0, u.ncols()).copy_from(u);
    for i in 0..size {
        padded[(i, u.ncols() + i)] = 1.0;
    }
    let q = padded.qr().compute_thin_Q();
    q.subcols(0, rank).to_owned()
}
