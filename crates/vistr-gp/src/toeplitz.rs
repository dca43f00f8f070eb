//! Symmetric positive-definite Toeplitz matrices: the Levinson–Durbin
//! factorisation of the inverse, and traces against Toeplitz matrices.
//!
//! On a regular grid `K'` is Toeplitz, so the Durbin recursion gives, in
//! `O(T²)` instead of the Cholesky's `O(T³)`, the prediction-error variances
//! `e_m` and the unit lower triangular `W` whose row `m` is the order-`m`
//! prediction-error filter, with `W K' Wᵀ = diag(e)`. So `L⁻¹ = diag(e)^-½ W`
//! (`L` the Cholesky factor), `log|K'| = Σ log e_m`, and the last filter is
//! the last column of `K'⁻¹`, from which the Gohberg–Semencul formula gives
//! the diagonal sums of `K'⁻¹` without forming it.
//!
//! Durbin is only weakly stable (its error grows with the condition number
//! like a Cholesky's, but its residual is not guaranteed small), so
//! [`Durbin::factor`] refuses when a reflection coefficient comes too close
//! to ±1 or the normwise backward error of the last filter is above
//! [`MAX_BACKWARD_ERROR`]; callers then take the dense Cholesky path.

use faer::linalg::matmul::triangular::{BlockStructure, matmul};
use faer::{Accum, Mat, MatRef};

/// Refuse once `1 − κ_m²` (the factor by which the prediction error shrinks)
/// falls below this. `e_m` carries a relative error of about `ε / (1 − κ_m²)`
/// (2e-10 here); a smaller gap means `K'` is numerically singular, which is
/// the jittered Cholesky's job.
pub(crate) const MIN_REFLECTION_GAP: f64 = 1e-6;

/// Refuse when the last filter `w` solves `K' w = e_{T−1} u_{T−1}` with a
/// normwise backward error `‖K' w − e u‖_∞ / (‖K'‖_∞ ‖w‖_∞ + e)` above this
/// (a backward-stable solve gives a small multiple of `ε = 2.2e-16`).
pub(crate) const MAX_BACKWARD_ERROR: f64 = 1e-13;

/// Why the Durbin recursion was not trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Unstable {
    /// Not positive, not finite, or `|κ_m|` within [`MIN_REFLECTION_GAP`] of 1.
    Reflection {
        /// The order `m` whose reflection coefficient failed.
        order: usize,
    },
    /// The backward error of the last filter.
    Residual(f64),
}

/// The symmetric Toeplitz matrix whose first column is `col`.
pub(crate) fn toeplitz(col: &[f64]) -> Mat<f64> {
    let n = col.len();
    Mat::from_fn(n, n, |i, j| col[i.abs_diff(j)])
}

/// The Durbin factorisation `W K' Wᵀ = diag(e)` of a symmetric Toeplitz `K'`.
#[derive(Debug, Clone)]
pub(crate) struct Durbin {
    /// `Wᵀ`, unit upper triangular: column `m` is the order-`m` filter
    /// (stored transposed so the recursion writes contiguous columns).
    wt: Mat<f64>,
    /// Prediction-error variances `e_0 ≥ e_1 ≥ … > 0`.
    e: Vec<f64>,
}

impl Durbin {
    /// Factorises the symmetric Toeplitz matrix with first column `col`.
    pub(crate) fn factor(col: &[f64]) -> Result<Self, Unstable> {
        let n = col.len();
        if n == 0 || !(col[0].is_finite() && col[0] > 0.0) {
            return Err(Unstable::Reflection { order: 0 });
        }
        let mut wt = Mat::<f64>::zeros(n, n);
        let mut e = vec![0.0; n];
        // rev[i] = col[n − 1 − i], so reversed stretches of col are slices.
        let rev: Vec<f64> = col.iter().rev().copied().collect();
        // phi[j − 1] = φ_{m,j}: x̂_m = Σ_j φ_{m,j} x_{m−j}.
        let mut phi = vec![0.0; n];
        let mut prev = vec![0.0; n];
        e[0] = col[0];
        wt[(0, 0)] = 1.0;
        for m in 1..n {
            // Σ_{j=1}^{m−1} φ_{m−1,j} col_{m−j}; col_{m−1}, …, col_1 is rev[n−m..n−1].
            let acc = col[m] - dot(&phi[..m - 1], &rev[n - m..n - 1]);
            let k = acc / e[m - 1];
            let gap = 1.0 - k * k;
            if !(gap.is_finite() && gap >= MIN_REFLECTION_GAP) {
                return Err(Unstable::Reflection { order: m });
            }
            // φ_{m,j} = φ_{m−1,j} − κ φ_{m−1,m−j}.
            prev[..m - 1].copy_from_slice(&phi[..m - 1]);
            let old = &prev[..m - 1];
            for (p, (a, b)) in phi[..m - 1].iter_mut().zip(old.iter().zip(old.iter().rev())) {
                *p = a - k * b;
            }
            phi[m - 1] = k;
            e[m] = e[m - 1] * gap;
            let column = wt.col_mut(m).try_as_col_major_mut().expect("a fresh Mat is column-major").as_slice_mut();
            // Row m of W: W[m, m − j] = −φ_{m,j}, W[m, m] = 1.
            for (w, p) in column[..m].iter_mut().zip(phi[..m].iter().rev()) {
                *w = -p;
            }
            column[m] = 1.0;
        }
        let durbin = Self { wt, e };
        let eta = durbin.backward_error(col);
        if eta.is_nan() || eta > MAX_BACKWARD_ERROR {
            return Err(Unstable::Residual(eta));
        }
        Ok(durbin)
    }

    fn last_filter(&self) -> &[f64] {
        let n = self.e.len();
        self.wt.col(n - 1).try_as_col_major().expect("column-major").as_slice()
    }

    /// Normwise backward error of `K' w = e_{T−1} u_{T−1}` for the last filter.
    fn backward_error(&self, col: &[f64]) -> f64 {
        let n = col.len();
        let w = self.last_filter();
        let e_last = self.e[n - 1];
        let mut residual = 0.0f64;
        let rev: Vec<f64> = col.iter().rev().copied().collect();
        for i in 0..n {
            // Σ_{j<i} col_{i−j} w_j + Σ_{j≥i} col_{j−i} w_j; col_i, …, col_1 is rev[n−1−i..n−1].
            let left = dot(&w[..i], &rev[n - 1 - i..n - 1]);
            let right = dot(&w[i..], &col[..n - i]);
            let r = left + right - if i == n - 1 { e_last } else { 0.0 };
            residual = residual.max(r.abs());
        }
        let norm_k = col[0].abs() + 2.0 * col[1..].iter().map(|c| c.abs()).sum::<f64>();
        let norm_w = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        residual / (norm_k * norm_w + e_last)
    }

    /// `log|K'| = Σ_m log e_m`.
    pub(crate) fn log_det(&self) -> f64 {
        self.e.iter().map(|e| e.ln()).sum()
    }

    /// `L⁻¹ D = diag(e)^-½ W D`, the whitened right-hand sides.
    pub(crate) fn whiten(&self, d: MatRef<'_, f64>, par: faer::Par) -> Mat<f64> {
        let mut z = unit_triangular_product(self.wt.transpose(), BlockStructure::UnitTriangularLower, d, par);
        self.scale_rows(z.as_mut());
        z
    }

    /// `L⁻ᵀ Z = Wᵀ diag(e)^-½ Z`; applied to `L⁻¹ D` it gives `K'⁻¹ D`.
    pub(crate) fn unwhiten(&self, z: MatRef<'_, f64>, par: faer::Par) -> Mat<f64> {
        let mut scaled = z.to_owned();
        self.scale_rows(scaled.as_mut());
        unit_triangular_product(self.wt.as_ref(), BlockStructure::UnitTriangularUpper, scaled.as_ref(), par)
    }

    fn scale_rows(&self, mut z: faer::MatMut<'_, f64>) {
        let inv_sqrt: Vec<f64> = self.e.iter().map(|e| 1.0 / e.sqrt()).collect();
        for c in 0..z.ncols() {
            for (v, s) in z.as_mut().col_mut(c).iter_mut().zip(&inv_sqrt) {
                *v *= s;
            }
        }
    }

    /// The diagonal sums `s_k = Σ_i (K'⁻¹)_{i+k,i}`, `k = 0..T`.
    ///
    /// Gohberg–Semencul: with `x = w / e_{T−1}` the first column of `K'⁻¹`
    /// (`w` the last filter reversed), `K'⁻¹ = (L(x) L(x)ᵀ − L(v) L(v)ᵀ) / x_0`
    /// where `L(·)` is lower triangular Toeplitz and `v = (0, x_{T−1}, …, x_1)`.
    /// For `L(u) L(u)ᵀ` the `k`-th diagonal sums to `Σ_p (T − k − p) u_p u_{p+k}`.
    pub(crate) fn inverse_diagonal_sums(&self) -> Vec<f64> {
        let n = self.e.len();
        let w = self.last_filter();
        // u = x · e_{T−1} = w reversed (u_0 = 1), v likewise; 1/x_0 = e_{T−1}.
        let u: Vec<f64> = w.iter().rev().copied().collect();
        let mut v = vec![0.0; n];
        v[1..].copy_from_slice(&w[..n - 1]);
        let scale = 1.0 / self.e[n - 1];
        // uw_q = (T − q) u_q carries the weight of the pair (q − k, q).
        let uw: Vec<f64> = u.iter().enumerate().map(|(p, x)| (n - p) as f64 * x).collect();
        let vw: Vec<f64> = v.iter().enumerate().map(|(p, x)| (n - p) as f64 * x).collect();
        (0..n)
            .map(|k| {
                let m = n - k;
                // Σ_p (T − k − p)(u_p u_{p+k} − v_p v_{p+k}).
                scale * (dot(&u[..m], &uw[k..]) - dot(&v[..m], &vw[k..]))
            })
            .collect()
    }
}

/// `T B` for a unit triangular `T` (`structure` says which triangle).
fn unit_triangular_product(
    t: MatRef<'_, f64>,
    structure: BlockStructure,
    b: MatRef<'_, f64>,
    par: faer::Par,
) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(b.nrows(), b.ncols());
    matmul(
        out.as_mut(),
        BlockStructure::Rectangular,
        Accum::Replace,
        t,
        structure,
        b,
        BlockStructure::Rectangular,
        1.0,
        par,
    );
    out
}

/// `Σ_i a_i b_i` with eight partial sums, so the loop vectorises.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        let (x, y): (&[f64; 8], &[f64; 8]) = (x.try_into().expect("chunk of 8"), y.try_into().expect("chunk of 8"));
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// Diagonal sums `s_k = Σ_i G_{i+k,i}` of the lower triangle of a square `G`.
pub(crate) fn lower_diagonal_sums(g: MatRef<'_, f64>) -> Vec<f64> {
    let n = g.nrows();
    let mut s = vec![0.0; n];
    for c in 0..n {
        for (r, v) in g.col(c).iter().enumerate().skip(c) {
            s[r - c] += v;
        }
    }
    s
}

/// `tr(X T(c))` for a symmetric `X` with diagonal sums `s_k` and the
/// symmetric Toeplitz `T(c)`: `c_0 s_0 + 2 Σ_{k≥1} c_k s_k`.
pub(crate) fn trace_with_toeplitz(sums: &[f64], c: &[f64]) -> f64 {
    c[0] * sums[0] + 2.0 * c[1..].iter().zip(&sums[1..]).map(|(a, b)| a * b).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cholesky::{JitterPolicy, JitteredCholesky};

    fn column(n: usize, length_scale: f64, noise: f64) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let r = k as f64 / length_scale;
                (-0.5 * r * r).exp() + if k == 0 { noise } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn toeplitz_is_symmetric_with_the_given_column() {
        let t = toeplitz(&[1.0, 0.5, 0.25]);
        assert!((t[(2, 0)] - 0.25).abs() < 1e-15 && (t[(1, 2)] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn durbin_matches_the_dense_cholesky_and_inverse() {
        let col = column(40, 3.0, 0.1);
        let k = toeplitz(&col);
        let durbin = Durbin::factor(&col).unwrap();
        let chol = JitteredCholesky::factor(k.as_ref(), "K", &JitterPolicy::default()).unwrap();
        assert!((durbin.log_det() - chol.log_det()).abs() < 1e-11 * chol.log_det().abs());
        // L⁻¹ from Durbin is the Cholesky's L⁻¹.
        let eye = Mat::<f64>::identity(40, 40);
        let linv = durbin.whiten(eye.as_ref(), faer::Par::Seq);
        let back = chol.l() * &linv;
        assert!((&back - &eye).norm_max() < 1e-11);
        let inv = chol.inverse();
        let dense = lower_diagonal_sums(inv.as_ref());
        for (a, b) in durbin.inverse_diagonal_sums().iter().zip(&dense) {
            assert!((a - b).abs() < 1e-10 * dense[0], "{a} vs {b}");
        }
        let a = durbin.unwhiten(linv.as_ref(), faer::Par::Seq);
        assert!((&a - &inv).norm_max() < 1e-10 * inv.norm_max());
    }

    #[test]
    fn near_singular_matrices_are_refused() {
        // Almost no noise under a long length scale: κ_1 ≈ 1.
        assert!(matches!(Durbin::factor(&column(50, 2000.0, 1e-14)), Err(Unstable::Reflection { .. })));
        assert!(matches!(Durbin::factor(&[0.0, 0.0]), Err(Unstable::Reflection { order: 0 })));
        // Indefinite: |κ_1| > 1.
        assert!(matches!(Durbin::factor(&[1.0, 1.5]), Err(Unstable::Reflection { order: 1 })));
    }

    #[test]
    fn trace_against_a_toeplitz_matches_the_dense_trace() {
        let x = toeplitz(&[3.0, 1.0, 0.5, 0.2]);
        let x = Mat::from_fn(4, 4, |i, j| x[(i, j)] + (i * j) as f64 * 0.1);
        let c = [0.7, -0.3, 0.2, 0.1];
        let dense = (&x * toeplitz(&c)).diagonal().column_vector().iter().sum::<f64>();
        let got = trace_with_toeplitz(&lower_diagonal_sums(x.as_ref()), &c);
        assert!((got - dense).abs() < 1e-13);
    }
}
