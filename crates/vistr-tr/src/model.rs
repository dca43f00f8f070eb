//! The fitted model and its prediction from bit-packed masks.

use faer::{Mat, MatRef};
use rayon::prelude::*;
use vistr_data::{Angles, Mask};

use crate::TrError;
use crate::basis::MaskBasis;
use crate::gram::check_shape;
use crate::runs::{row_dot, row_dots};

/// Whether the model has a constant term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Intercept {
    /// `â = B_h X B_w + b`: the projected frames and the angles are centred
    /// before ALS and `b = mean(a) - sum_r C_h^r mean(V) c^r`. The default: joint angles
    /// have offsets that the paper's form can only absorb through the mask's
    /// mean shape (see `docs/tensor-regression.md` for the comparison).
    #[default]
    Fitted,
    /// The paper's exact form `â = B_h X B_w`.
    None,
}

/// How a fit went.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FitReport {
    /// The number of training frames.
    pub frames: usize,
    /// P.
    pub rank_h: usize,
    /// Q.
    pub rank_w: usize,
    /// R, the number of bilinear terms.
    pub terms: usize,
    /// The share of `||Y||_F^2` kept by `U_h`.
    pub kept_share_h: f64,
    /// The share of `||Y||_F^2` kept by `U_w`.
    pub kept_share_w: f64,
    /// ALS sweeps.
    pub iterations: usize,
    /// Whether ALS met its tolerance.
    pub converged: bool,
    /// The ALS objective after each sweep.
    pub objective: Vec<f64>,
}

/// A fitted tensor regression `â = sum_{r < R} B_h^r X B_w^r + b` with R
/// bilinear terms (R = 1: the paper's `â = B_h X B_w + b`).
///
/// Each term is stored in the normalised form of [`crate::AlsFit`] (`B_w^r`
/// of unit norm, the scale in `B_h^r`). For R > 1 the individual terms are
/// not identifiable (only their sum is), so read them as one factorisation
/// among many of the same model.
///
/// Serialisable with serde (for embedding in a larger model file); the payload
/// is validated on deserialisation.
///
/// (The serde impls are in `store`, through its versioned stored form.)
#[derive(Clone, Debug)]
pub struct TensorRegression {
    pub(crate) height: usize,
    pub(crate) width: usize,
    pub(crate) joints: usize,
    pub(crate) terms: usize,
    /// `B_h^r[j, row]` at `b_h_t[(row R + r) J + j]`: H x RJ row-major, so a mask
    /// row's weights for all terms hit R J contiguous values.
    pub(crate) b_h_t: Vec<f64>,
    /// `B_w^r[c]` at `b_w[r W + c]` (term-major, R x W).
    pub(crate) b_w: Vec<f64>,
    /// Prefix sums of the `B_w^r`, (W + 1) x R row-major:
    /// `cumulative_b_w[c R + r] = sum(B_w^r[..c])`.
    pub(crate) cumulative_b_w: Vec<f64>,
    pub(crate) intercept: Vec<f64>,
    pub(crate) intercept_kind: Intercept,
    /// `[C_h^1 ... C_h^R]`, J x RP.
    pub(crate) c_h: Mat<f64>,
    /// `[c^1; ...; c^R]`, term-major, R Q values.
    pub(crate) c_w: Vec<f64>,
    pub(crate) report: FitReport,
}

impl TensorRegression {
    /// `B_h^r = C_h^r U_h^T`, `B_w^r = U_w c^r`.
    pub(crate) fn from_parts(
        basis: &MaskBasis,
        c_h: &Mat<f64>,
        c_w: &[f64],
        intercept: Vec<f64>,
        intercept_kind: Intercept,
        report: FitReport,
    ) -> Self {
        let (u_h, u_w) = (basis.u_h(), basis.u_w());
        let (p, q) = (u_h.ncols(), u_w.ncols());
        let terms = c_w.len() / q;
        let (joints, height, width) = (c_h.nrows(), u_h.nrows(), u_w.nrows());
        let mut b_h_t = vec![0.0; height * terms * joints];
        let mut b_w = Vec::with_capacity(terms * width);
        for r in 0..terms {
            let b_h = c_h.as_ref().subcols(r * p, p) * u_h.transpose();
            for row in 0..height {
                for j in 0..joints {
                    b_h_t[(row * terms + r) * joints + j] = b_h[(j, row)];
                }
            }
            let c_r = &c_w[r * q..(r + 1) * q];
            b_w.extend((0..width).map(|c| (0..q).map(|k| u_w[(c, k)] * c_r[k]).sum::<f64>()));
        }
        Self::from_coefficients(
            height,
            width,
            joints,
            terms,
            b_h_t,
            b_w,
            intercept,
            intercept_kind,
            c_h.clone(),
            c_w.to_vec(),
            report,
        )
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_coefficients(
        height: usize,
        width: usize,
        joints: usize,
        terms: usize,
        b_h_t: Vec<f64>,
        b_w: Vec<f64>,
        intercept: Vec<f64>,
        intercept_kind: Intercept,
        c_h: Mat<f64>,
        c_w: Vec<f64>,
        report: FitReport,
    ) -> Self {
        let mut cumulative_b_w = vec![0.0; (width + 1) * terms];
        for c in 0..width {
            for r in 0..terms {
                cumulative_b_w[(c + 1) * terms + r] = cumulative_b_w[c * terms + r] + b_w[r * width + c];
            }
        }
        Self { height, width, joints, terms, b_h_t, b_w, cumulative_b_w, intercept, intercept_kind, c_h, c_w, report }
    }

    /// The mask height H.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The mask width W.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The number of joints J.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// R, the number of bilinear terms.
    pub fn terms(&self) -> usize {
        self.terms
    }

    /// Term r's `B_h^r`, J x H.
    ///
    /// # Panics
    /// If `r >= R`.
    #[track_caller]
    pub fn b_h_term(&self, r: usize) -> Mat<f64> {
        assert!(r < self.terms, "term {r} of {}", self.terms);
        let stride = self.terms * self.joints;
        Mat::from_fn(self.joints, self.height, |j, row| self.b_h_t[row * stride + r * self.joints + j])
    }

    /// Term r's `B_w^r`, length W, unit norm (the term's scale is in `B_h^r`).
    ///
    /// # Panics
    /// If `r >= R`.
    #[track_caller]
    pub fn b_w_term(&self, r: usize) -> &[f64] {
        assert!(r < self.terms, "term {r} of {}", self.terms);
        &self.b_w[r * self.width..(r + 1) * self.width]
    }

    /// The first term's `B_h^1`, J x H: the model's `B_h` when R = 1 (the
    /// paper's model), only a part of it otherwise.
    pub fn b_h(&self) -> Mat<f64> {
        self.b_h_term(0)
    }

    /// The first term's `B_w^1`, length W, unit norm: the model's `B_w` when
    /// R = 1 (the scale of the bilinear form is in `B_h`), only a part of it
    /// otherwise.
    pub fn b_w(&self) -> &[f64] {
        self.b_w_term(0)
    }

    /// The constant term `b` (zeros for [`Intercept::None`]).
    pub fn intercept(&self) -> &[f64] {
        &self.intercept
    }

    /// Which form the model has.
    pub fn intercept_kind(&self) -> Intercept {
        self.intercept_kind
    }

    /// `[C_h^1 ... C_h^R]`, J x RP (columns `r P .. (r + 1) P` are term r's);
    /// for R = 1, the paper's `C_h`.
    pub fn c_h(&self) -> MatRef<'_, f64> {
        self.c_h.as_ref()
    }

    /// `[c^1; ...; c^R]`, R Q values, term-major, each of unit norm; for R = 1,
    /// the paper's `C_w`.
    pub fn c_w(&self) -> &[f64] {
        &self.c_w
    }

    /// How the fit went.
    pub fn report(&self) -> &FitReport {
        &self.report
    }

    /// Writes `â = sum_r B_h^r (X B_w^r) + b` into `out` (length J).
    ///
    /// One pass over the mask's words: each row's runs give the R values
    /// `X[row, :] B_w^r` from the prefix sums of the `B_w^r`, and each non-empty
    /// row adds `sum_r weight_r B_h^r[:, row]`. Empty rows cost one word test
    /// each.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask is not H x W.
    ///
    /// # Panics
    /// If `out.len() != J`.
    #[track_caller]
    pub fn predict_into(&self, mask: &Mask, out: &mut [f64]) -> Result<(), TrError> {
        assert_eq!(out.len(), self.joints, "a prediction has {} joints", self.joints);
        check_shape(mask, self.height, self.width, 0)?;
        out.copy_from_slice(&self.intercept);
        let words_per_row = mask.words_per_row().max(1);
        let rows = mask.words().chunks_exact(words_per_row).enumerate();
        if self.terms == 1 {
            for (row, words) in rows {
                // One pass per row: empty rows yield `None` without a second scan.
                let Some(weight) = row_dot(words, &self.cumulative_b_w) else {
                    continue;
                };
                let column = &self.b_h_t[row * self.joints..(row + 1) * self.joints];
                for (o, b) in out.iter_mut().zip(column) {
                    *o += weight * b;
                }
            }
            return Ok(());
        }
        let stride = self.terms * self.joints;
        let mut weights = vec![0.0; self.terms];
        for (row, words) in rows {
            if !row_dots(words, &self.cumulative_b_w, &mut weights) {
                continue;
            }
            let columns = &self.b_h_t[row * stride..(row + 1) * stride];
            for (weight, column) in weights.iter().zip(columns.chunks_exact(self.joints)) {
                for (o, b) in out.iter_mut().zip(column) {
                    *o += weight * b;
                }
            }
        }
        Ok(())
    }

    /// `â = sum_r B_h^r X B_w^r + b` for one mask.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask is not H x W.
    pub fn predict(&self, mask: &Mask) -> Result<Vec<f64>, TrError> {
        let mut out = vec![0.0; self.joints];
        self.predict_into(mask, &mut out)?;
        Ok(out)
    }

    /// Predictions for many masks in parallel (rayon), one frame a mask.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] naming the first mask of the wrong size.
    pub fn predict_batch(&self, masks: &[Mask]) -> Result<Angles, TrError> {
        let mut out = vec![0.0; masks.len() * self.joints];
        out.par_chunks_mut(self.joints.max(1)).zip(masks.par_iter()).enumerate().try_for_each(
            |(index, (o, mask))| {
                check_shape(mask, self.height, self.width, index)?;
                self.predict_into(mask, o)
            },
        )?;
        Ok(Angles::from_rows(self.joints, out))
    }
}
