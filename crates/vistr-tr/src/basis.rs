//! The mode-h and mode-w Tucker factors of mask data, and projection onto them.

use faer::{Accum, Mat, MatRef, Par};
use vistr_data::Mask;
use vistr_tensor::{ModeRank, symmetric_eigen_descending};

use crate::TrError;
use crate::gram::{ModeGrams, check_shape};
use crate::runs::for_each_run;

/// Orthonormal factors `U_h` (H x P) and `U_w` (W x Q): the leading
/// eigenvectors of the mode Gram matrices, i.e. the leading left singular
/// vectors of the mode-h and mode-w unfoldings of the training tensor (the
/// truncated HOSVD factors of those modes).
#[derive(Clone, Debug)]
pub struct MaskBasis {
    u_h: Mat<f64>,
    u_w: Mat<f64>,
    energies_h: Vec<f64>,
    energies_w: Vec<f64>,
    /// `cumulative_w[c] = sum(U_w[..c, :])`, (W + 1) x Q row-major.
    cumulative_w: Vec<f64>,
}

impl MaskBasis {
    /// The factors for the rank rules `rank_h` (P) and `rank_w` (Q).
    ///
    /// # Errors
    /// A bad rank rule, a failed eigendecomposition, or [`TrError::EmptyMasks`].
    pub fn from_grams(grams: &ModeGrams, rank_h: ModeRank, rank_w: ModeRank) -> Result<Self, TrError> {
        if grams.energy() == 0 {
            return Err(TrError::EmptyMasks { frames: grams.frames() });
        }
        let (h, w) = (grams.height(), grams.width());
        let (vh, eh) = symmetric_eigen_descending(MatRef::from_row_major_slice(grams.gram_h(), h, h), 1)?;
        let (vw, ew) = symmetric_eigen_descending(MatRef::from_row_major_slice(grams.gram_w(), w, w), 2)?;
        let p = rank_h.resolve(1, h, &eh)?;
        let q = rank_w.resolve(2, w, &ew)?;
        Ok(Self::wrap(vh.subcols(0, p).to_owned(), vw.subcols(0, q).to_owned(), eh, ew))
    }

    /// Factors saved earlier (e.g. in a model file): `U_h` (H x P) and `U_w`
    /// (W x Q) with orthonormal columns, and all H and W eigenvalues of the
    /// mode Gram matrices, decreasing, as [`MaskBasis::energies_h`] and
    /// [`MaskBasis::energies_w`] gave them.
    ///
    /// # Errors
    /// [`TrError::Setting`] naming the factor that is empty, non-finite, not
    /// orthonormal (to 1e-6), or disagrees with its energies' count.
    pub fn from_factors(
        u_h: Mat<f64>,
        u_w: Mat<f64>,
        energies_h: Vec<f64>,
        energies_w: Vec<f64>,
    ) -> Result<Self, TrError> {
        for (name, u, energies) in [("U_h", &u_h, &energies_h), ("U_w", &u_w, &energies_w)] {
            let gram = u.transpose() * u;
            let orthonormal = (0..u.ncols())
                .all(|i| (0..u.ncols()).all(|j| (gram[(i, j)] - f64::from(u8::from(i == j))).abs() < 1e-6));
            if u.ncols() == 0 || u.ncols() > u.nrows() || energies.len() != u.nrows() || !orthonormal {
                return Err(TrError::Setting {
                    name,
                    value: u.ncols() as f64,
                    reason: "must have 1 to rows orthonormal columns and one energy per row",
                });
            }
        }
        Ok(Self::wrap(u_h, u_w, energies_h, energies_w))
    }

    fn wrap(u_h: Mat<f64>, u_w: Mat<f64>, energies_h: Vec<f64>, energies_w: Vec<f64>) -> Self {
        let q = u_w.ncols();
        let mut cumulative_w = vec![0.0; (u_w.nrows() + 1) * q];
        for c in 0..u_w.nrows() {
            for k in 0..q {
                cumulative_w[(c + 1) * q + k] = cumulative_w[c * q + k] + u_w[(c, k)];
            }
        }
        Self { u_h, u_w, energies_h, energies_w, cumulative_w }
    }

    /// `U_h`, H x P.
    pub fn u_h(&self) -> MatRef<'_, f64> {
        self.u_h.as_ref()
    }

    /// `U_w`, W x Q.
    pub fn u_w(&self) -> MatRef<'_, f64> {
        self.u_w.as_ref()
    }

    /// P, the mode-h rank.
    pub fn rank_h(&self) -> usize {
        self.u_h.ncols()
    }

    /// Q, the mode-w rank.
    pub fn rank_w(&self) -> usize {
        self.u_w.ncols()
    }

    /// All eigenvalues of the mode-h Gram matrix, decreasing (the squared
    /// singular values of the mode-h unfolding).
    pub fn energies_h(&self) -> &[f64] {
        &self.energies_h
    }

    /// All eigenvalues of the mode-w Gram matrix, decreasing.
    pub fn energies_w(&self) -> &[f64] {
        &self.energies_w
    }

    /// The share of the energy `||Y||_F^2` kept by the mode-h and mode-w factors.
    pub fn kept_shares(&self) -> (f64, f64) {
        let share = |e: &[f64], r: usize| {
            let total: f64 = e.iter().map(|v| v.max(0.0)).sum();
            e[..r].iter().map(|v| v.max(0.0)).sum::<f64>() / total
        };
        (share(&self.energies_h, self.rank_h()), share(&self.energies_w, self.rank_w()))
    }

    /// The projected frame `U_h^T X U_w` (P x Q, row-major), written into `out`.
    ///
    /// Only set pixels are touched: each row's runs give `X[r, :] U_w` from the
    /// prefix sums of `U_w`, and the non-empty rows are combined by one matrix
    /// product with the matching rows of `U_h`.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask does not match the factors.
    ///
    /// # Panics
    /// If `out.len() != P * Q`.
    #[track_caller]
    pub fn project_into(&self, mask: &Mask, index: usize, out: &mut [f64]) -> Result<(), TrError> {
        let (p, q) = (self.rank_h(), self.rank_w());
        assert_eq!(out.len(), p * q, "a projected frame has P x Q = {} values", p * q);
        check_shape(mask, self.u_h.nrows(), self.u_w.nrows(), index)?;
        let mut rows = Vec::new();
        let mut z = Vec::new();
        let cumulative = &self.cumulative_w;
        for row in 0..mask.height() {
            let words = mask.row_words(row);
            if words.iter().all(|&w| w == 0) {
                continue;
            }
            rows.push(row);
            let base = z.len();
            z.resize(base + q, 0.0);
            let target = &mut z[base..];
            for_each_run(words, |s, e| {
                let (hi, lo) = (&cumulative[e * q..(e + 1) * q], &cumulative[s * q..(s + 1) * q]);
                for ((t, a), b) in target.iter_mut().zip(hi).zip(lo) {
                    *t += a - b;
                }
            });
        }
        out.fill(0.0);
        if rows.is_empty() {
            return Ok(());
        }
        let u_rows = Mat::from_fn(rows.len(), p, |i, k| self.u_h[(rows[i], k)]);
        let z = MatRef::from_row_major_slice(&z, rows.len(), q);
        let target = faer::MatMut::from_row_major_slice_mut(out, p, q);
        faer::linalg::matmul::matmul(target, Accum::Replace, u_rows.transpose(), z, 1.0, Par::Seq);
        Ok(())
    }

    /// The projected frame `U_h^T X U_w` (P x Q, row-major).
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask does not match the factors.
    pub fn project(&self, mask: &Mask) -> Result<Vec<f64>, TrError> {
        let mut out = vec![0.0; self.rank_h() * self.rank_w()];
        self.project_into(mask, 0, &mut out)?;
        Ok(out)
    }
}
