//! The matrix normal distribution `MN(M, V, U)`.
//!
//! `X ~ MN_{n×m}(M, V, U)` with row covariance `V` (n×n) and column
//! covariance `U` (m×m) has density
//!
//! `p(X) = exp(−½ tr(U⁻¹ (X − M)ᵀ V⁻¹ (X − M))) / ((2π)^{nm/2} |V|^{m/2} |U|^{n/2})`,
//!
//! which is the density of `vec(X) ~ N(vec(M), U ⊗ V)` (column-stacking
//! `vec`). Everything here works with the Cholesky factors `L_V`, `L_U` and
//! never forms the `nm × nm` Kronecker product: the quadratic form is
//! `‖L_V⁻¹ (X − M) L_U⁻ᵀ‖²_F` and a sample is `M + L_V Z L_Uᵀ` with `Z`
//! standard normal.

use faer::{Mat, MatRef};
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::StandardNormal;

use crate::cholesky::{JitterPolicy, JitteredCholesky};
use crate::error::Result;

/// `MN(M, V, U)` with its covariance factors computed once.
#[derive(Debug, Clone)]
pub struct MatrixNormal {
    mean: Mat<f64>,
    row: JitteredCholesky,
    col: JitteredCholesky,
}

/// No jitter: a covariance passed by the user must be positive definite.
const STRICT: JitterPolicy = JitterPolicy { initial_relative: 1e-12, growth: 10.0, max_attempts: 0 };

impl MatrixNormal {
    /// `MN(mean, row_cov, col_cov)`.
    ///
    /// # Errors
    /// [`crate::GpError::NotPositiveDefinite`] if either covariance is not
    /// positive definite.
    ///
    /// # Panics
    /// If `row_cov` is not `n×n` or `col_cov` not `m×m` for an `n×m` mean.
    #[track_caller]
    pub fn new(mean: Mat<f64>, row_cov: MatRef<'_, f64>, col_cov: MatRef<'_, f64>) -> Result<Self> {
        let (n, m) = (mean.nrows(), mean.ncols());
        assert!(
            row_cov.nrows() == n && row_cov.ncols() == n,
            "row covariance must be {n}x{n}, got {}x{}",
            row_cov.nrows(),
            row_cov.ncols()
        );
        assert!(
            col_cov.nrows() == m && col_cov.ncols() == m,
            "column covariance must be {m}x{m}, got {}x{}",
            col_cov.nrows(),
            col_cov.ncols()
        );
        Ok(Self {
            mean,
            row: JitteredCholesky::factor(row_cov, "row covariance V", &STRICT)?,
            col: JitteredCholesky::factor(col_cov, "column covariance U", &STRICT)?,
        })
    }

    /// Builds the distribution from already computed factors.
    pub(crate) fn from_factors(mean: Mat<f64>, row: JitteredCholesky, col: JitteredCholesky) -> Self {
        Self { mean, row, col }
    }

    /// The mean `M`.
    pub fn mean(&self) -> MatRef<'_, f64> {
        self.mean.as_ref()
    }

    /// `log p(X)`.
    ///
    /// # Panics
    /// If `x` does not have the shape of the mean.
    #[track_caller]
    pub fn log_density(&self, x: MatRef<'_, f64>) -> f64 {
        let (n, m) = (self.mean.nrows(), self.mean.ncols());
        assert!(x.nrows() == n && x.ncols() == m, "X must be {n}x{m}, got {}x{}", x.nrows(), x.ncols());
        let d = x - &self.mean;
        // A = L_V⁻¹ D (n×m); Bᵀ = L_U⁻¹ Aᵀ (m×n); quadratic form = ‖B‖².
        let a = self.row.whiten(d.as_ref());
        let b = self.col.whiten(a.transpose());
        let quad = b.squared_norm_l2();
        let (nf, mf) = (n as f64, m as f64);
        -0.5 * (nf * mf * (2.0 * std::f64::consts::PI).ln() + mf * self.row.log_det() + nf * self.col.log_det() + quad)
    }

    /// One draw `M + L_V Z L_Uᵀ`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Mat<f64> {
        let (n, m) = (self.mean.nrows(), self.mean.ncols());
        let z = Mat::from_fn(n, m, |_, _| -> f64 { StandardNormal.sample(rng) });
        let lz = self.row.l() * z;
        &self.mean + lz * self.col.l().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn spd(n: usize, seed: f64) -> Mat<f64> {
        let b = Mat::from_fn(n, n, |i, j| ((i * 7 + j * 3) as f64 * seed).sin());
        let mut a = &b * b.transpose();
        for i in 0..n {
            a[(i, i)] += 0.5;
        }
        a
    }

    /// Explicit `N(vec M, U ⊗ V)` log-density, only for the test.
    fn kron_log_density(x: &Mat<f64>, m: &Mat<f64>, v: &Mat<f64>, u: &Mat<f64>) -> f64 {
        let (n, p) = (m.nrows(), m.ncols());
        let big = Mat::from_fn(n * p, n * p, |r, c| u[(r / n, c / n)] * v[(r % n, c % n)]);
        let d = Mat::from_fn(n * p, 1, |r, _| x[(r % n, r / n)] - m[(r % n, r / n)]);
        let ch = JitteredCholesky::factor(big.as_ref(), "kron", &STRICT).unwrap();
        let w = ch.whiten(d.as_ref());
        -0.5 * ((n * p) as f64 * (2.0 * std::f64::consts::PI).ln() + ch.log_det() + w.squared_norm_l2())
    }

    #[test]
    fn log_density_equals_the_kronecker_form() {
        let (n, p) = (5, 3);
        let v = spd(n, 0.37);
        let u = spd(p, 1.13);
        let m = Mat::from_fn(n, p, |i, j| (i as f64) * 0.1 - (j as f64) * 0.2);
        let x = Mat::from_fn(n, p, |i, j| ((i + 2 * j) as f64).cos());
        let mn = MatrixNormal::new(m.clone(), v.as_ref(), u.as_ref()).unwrap();
        let a = mn.log_density(x.as_ref());
        let b = kron_log_density(&x, &m, &v, &u);
        assert!((a - b).abs() < 1e-10 * b.abs().max(1.0), "{a} vs {b}");
    }

    #[test]
    fn samples_have_the_kronecker_covariance() {
        // Cov(X_ij, X_kl) = V_ik U_jl. Check two entries by Monte Carlo.
        let (n, p) = (3, 2);
        let v = spd(n, 0.37);
        let u = spd(p, 1.13);
        let mn = MatrixNormal::new(Mat::zeros(n, p), v.as_ref(), u.as_ref()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let draws = 40_000;
        let (mut c00_11, mut c10_01) = (0.0, 0.0);
        for _ in 0..draws {
            let x = mn.sample(&mut rng);
            c00_11 += x[(0, 0)] * x[(1, 1)];
            c10_01 += x[(1, 0)] * x[(0, 1)];
        }
        let (c00_11, c10_01) = (c00_11 / draws as f64, c10_01 / draws as f64);
        // Standard error of a product moment is about sqrt(V00 V11 U00 U11 / draws).
        let se = (v[(0, 0)] * v[(1, 1)] * u[(0, 0)] * u[(1, 1)] / draws as f64).sqrt();
        let want = v[(0, 1)] * u[(0, 1)];
        assert!((c00_11 - want).abs() < 5.0 * se, "{c00_11} vs {want} (se {se})");
        assert!((c10_01 - want).abs() < 5.0 * se, "{c10_01} vs {want} (se {se})");
    }

    #[test]
    fn rejects_a_singular_covariance() {
        let v = Mat::<f64>::zeros(2, 2);
        let u = Mat::<f64>::identity(1, 1);
        assert!(MatrixNormal::new(Mat::zeros(2, 1), v.as_ref(), u.as_ref()).is_err());
    }
}
