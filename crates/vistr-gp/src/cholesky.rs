//! A Cholesky factorisation that adds escalating jitter when it must, and
//! says how much it added.
//!
//! Gram matrices of smooth kernels on dense grids are numerically singular
//! long before they are mathematically so. When the plain factorisation hits a
//! non-positive pivot, `ε · mean(diag A)` is added to the diagonal and the
//! factorisation retried, with `ε` multiplied by [`JitterPolicy::growth`] each
//! time, up to [`JitterPolicy::max_attempts`] retries. The jitter actually
//! used is returned with the factor, so callers can report it.

use faer::linalg::solvers::Llt;
use faer::{Mat, MatRef, Side};

use crate::error::{GpError, Result};

/// How much jitter to try, and how often.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JitterPolicy {
    /// First jitter, relative to the mean of the diagonal.
    pub initial_relative: f64,
    /// Factor by which the jitter grows after each failed attempt.
    pub growth: f64,
    /// Number of retries with jitter after the plain attempt.
    pub max_attempts: usize,
}

impl Default for JitterPolicy {
    /// `1e-10`, growing ×10, at most 7 retries (so at most `1e-4 · mean diag`).
    fn default() -> Self {
        Self { initial_relative: 1e-10, growth: 10.0, max_attempts: 7 }
    }
}

impl JitterPolicy {
    /// Checks the policy.
    ///
    /// # Errors
    /// [`GpError::InvalidSetting`] if `initial_relative` is not positive or
    /// `growth` is not above one.
    pub fn check(&self) -> Result<()> {
        if !(self.initial_relative.is_finite() && self.initial_relative > 0.0) {
            return Err(GpError::InvalidSetting {
                name: "initial_relative",
                value: self.initial_relative,
                reason: "must be finite and positive",
            });
        }
        if !(self.growth.is_finite() && self.growth > 1.0) {
            return Err(GpError::InvalidSetting {
                name: "growth",
                value: self.growth,
                reason: "must be finite and greater than 1",
            });
        }
        Ok(())
    }
}

/// A lower Cholesky factor `L` with `L Lᵀ = A + jitter · I`.
#[derive(Debug, Clone)]
pub struct JitteredCholesky {
    llt: Llt<f64>,
    jitter: f64,
}

impl JitteredCholesky {
    /// Factorises the symmetric matrix `a` (only its lower triangle is read).
    ///
    /// `what` names the matrix in the error message.
    ///
    /// # Errors
    /// [`GpError::NotPositiveDefinite`] if every attempt failed, and
    /// [`GpError::NonFinite`] if the diagonal holds a NaN or an infinity.
    ///
    /// # Panics
    /// If `a` is not square.
    #[track_caller]
    pub fn factor(a: MatRef<'_, f64>, what: &'static str, policy: &JitterPolicy) -> Result<Self> {
        assert!(a.nrows() == a.ncols(), "matrix must be square");
        let n = a.nrows();
        let mut diag_mean = 0.0;
        for i in 0..n {
            let d = a[(i, i)];
            if !d.is_finite() {
                return Err(GpError::NonFinite { what, value: d });
            }
            diag_mean += d;
        }
        diag_mean = if n > 0 { diag_mean / n as f64 } else { 1.0 };
        let scale = if diag_mean > 0.0 { diag_mean } else { 1.0 };
        let mut jitter = 0.0;
        let mut last_pivot = 0;
        for attempt in 0..=policy.max_attempts {
            if attempt > 0 {
                jitter = scale * policy.initial_relative * policy.growth.powi(attempt as i32 - 1);
            }
            let result = if jitter == 0.0 {
                a.llt(Side::Lower)
            } else {
                let mut b = a.to_owned();
                for i in 0..n {
                    b[(i, i)] += jitter;
                }
                b.llt(Side::Lower)
            };
            match result {
                Ok(llt) => return Ok(Self { llt, jitter }),
                Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => {
                    last_pivot = index;
                }
            }
        }
        Err(GpError::NotPositiveDefinite { what, dim: n, pivot: last_pivot, jitter })
    }

    /// The jitter added to the diagonal (zero if none was needed).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// The lower factor `L`.
    pub fn l(&self) -> MatRef<'_, f64> {
        self.llt.L()
    }

    /// `log det(A + jitter I) = 2 Σ log L_ii`.
    pub fn log_det(&self) -> f64 {
        let l = self.l();
        (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>() * 2.0
    }

    /// `(A + jitter I)⁻¹ B`.
    pub fn solve(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        use faer::linalg::solvers::Solve;
        self.llt.solve(b)
    }

    /// `(A + jitter I)⁻¹`, symmetric.
    pub fn inverse(&self) -> Mat<f64> {
        use faer::linalg::solvers::DenseSolveCore;
        self.llt.inverse()
    }

    /// `L⁻¹ B` (forward substitution), used to whiten.
    pub fn whiten(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let mut x = b.to_owned();
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            self.l(),
            x.as_mut(),
            faer::get_global_parallelism(),
        );
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::float_cmp)] // "no jitter" is exactly zero.
    fn no_jitter_for_a_well_conditioned_matrix() {
        let a = Mat::from_fn(3, 3, |i, j| if i == j { 2.0 } else { 0.5 });
        let c = JitteredCholesky::factor(a.as_ref(), "A", &JitterPolicy::default()).unwrap();
        assert_eq!(c.jitter(), 0.0);
        let l = c.l();
        let back = l * l.transpose();
        assert!((&back - &a).norm_max() < 1e-14);
        // det = (2 − 0.5)² (2 + 2·0.5) = 6.75
        assert!((c.log_det() - 6.75f64.ln()).abs() < 1e-13);
    }

    #[test]
    fn jitter_rescues_a_singular_matrix_and_is_reported() {
        // Rank one: all ones.
        let a = Mat::from_fn(4, 4, |_, _| 1.0);
        let c = JitteredCholesky::factor(a.as_ref(), "A", &JitterPolicy::default()).unwrap();
        assert!(c.jitter() > 0.0 && c.jitter() <= 1e-4, "{}", c.jitter());
    }

    #[test]
    fn an_indefinite_matrix_is_an_error_naming_it() {
        let a = Mat::from_fn(2, 2, |i, j| if i == j { -1.0 } else { 0.0 });
        let err = JitteredCholesky::factor(a.as_ref(), "Sigma", &JitterPolicy::default()).unwrap_err();
        match err {
            GpError::NotPositiveDefinite { what, dim, .. } => {
                assert_eq!((what, dim), ("Sigma", 2));
            }
            other => panic!("unexpected {other:?}"),
        }
    }
}
