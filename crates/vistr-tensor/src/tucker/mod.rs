//! The Tucker model `X ≈ G x_1 U_1 x_2 U_2 ... x_N U_N` and its fits.

mod hooi;
mod hosvd;

pub use hooi::HooiSettings;

use faer::{Mat, MatRef};

use crate::Tensor;

/// A Tucker model: a core `G` (`R_1 x ... x R_N`) and one factor `U_n`
/// (`I_n x R_n`, orthonormal columns) per mode.
#[derive(Clone, Debug)]
pub struct Tucker {
    core: Tensor<f64>,
    factors: Vec<Mat<f64>>,
    iterations: usize,
    relative_errors: Vec<f64>,
}

impl Tucker {
    /// The core tensor.
    pub fn core(&self) -> &Tensor<f64> {
        &self.core
    }

    /// The factor matrices, one per mode.
    pub fn factors(&self) -> &[Mat<f64>] {
        &self.factors
    }

    /// The factor of mode `mode`.
    ///
    /// # Panics
    /// If `mode` is out of range.
    #[track_caller]
    pub fn factor(&self, mode: usize) -> MatRef<'_, f64> {
        self.factors[mode].as_ref()
    }

    /// The rank of each mode.
    pub fn ranks(&self) -> Vec<usize> {
        self.core.shape().to_vec()
    }

    /// The number of HOOI sweeps run (0 for HOSVD).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The relative reconstruction error after each HOOI sweep (empty for HOSVD).
    pub fn error_history(&self) -> &[f64] {
        &self.relative_errors
    }

    /// The full tensor `G x_1 U_1 ... x_N U_N`.
    pub fn reconstruct(&self) -> Tensor<f64> {
        let refs: Vec<MatRef<'_, f64>> = self.factors.iter().map(Mat::as_ref).collect();
        self.core.multi_mode_product(&refs, None, false)
    }

    /// `||X - reconstruction||_F / ||X||_F`, computed from the full reconstruction.
    ///
    /// # Panics
    /// If `x` does not have the model's shape.
    #[track_caller]
    pub fn relative_error(&self, x: &Tensor<f64>) -> f64 {
        let norm = x.frobenius_norm();
        let distance = x.distance(&self.reconstruct());
        if norm > 0.0 { distance / norm } else { distance }
    }
}

/// The core `X x_1 U_1^T ... x_N U_N^T` of a tensor for given factors.
fn project(x: &Tensor<f64>, factors: &[Mat<f64>], skip: Option<usize>) -> Tensor<f64> {
    let refs: Vec<MatRef<'_, f64>> = factors.iter().map(Mat::as_ref).collect();
    x.multi_mode_product(&refs, skip, true)
}

/// The relative error implied by the core's norm, `sqrt(|X|^2 - |G|^2) / |X|`,
/// valid for orthonormal factors and the optimal core (TensorLy's measure).
fn implied_error(norm_x: f64, core: &Tensor<f64>) -> f64 {
    let residual = (norm_x * norm_x - core.frobenius_norm().powi(2)).abs().sqrt();
    if norm_x > 0.0 { residual / norm_x } else { residual }
}
