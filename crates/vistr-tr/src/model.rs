//! The fitted model and its prediction from bit-packed masks.

use faer::{Mat, MatRef};
use rayon::prelude::*;
use vistr_data::Mask;

use crate::TrError;
use crate::basis::MaskBasis;
use crate::runs::{prefix_sums, row_dot};
use crate::settings::{Intercept, check_mask};

/// How a fit went.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FitReport {
    /// The number of training frames.
    pub frames: usize,
    /// P.
    pub rank_h: usize,
    /// Q.
    pub rank_w: usize,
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

/// A fitted bilinear tensor regression `â = B_h X B_w + b`.
///
/// Serialisable with serde (for embedding in a larger model file); the payload
/// is validated on deserialisation.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(into = "crate::store::StoredModel", try_from = "crate::store::StoredModel")]
pub struct TensorRegression {
    pub(crate) height: usize,
    pub(crate) width: usize,
    pub(crate) joints: usize,
    /// `B_h^T`, H x J row-major, so a mask row's weight hits J contiguous values.
    pub(crate) b_h_t: Vec<f64>,
    pub(crate) b_w: Vec<f64>,
    /// Prefix sums of `B_w` (length W + 1).
    pub(crate) cumulative_b_w: Vec<f64>,
    pub(crate) intercept: Vec<f64>,
    pub(crate) intercept_kind: Intercept,
    pub(crate) c_h: Mat<f64>,
    pub(crate) c_w: Vec<f64>,
    pub(crate) report: FitReport,
}

impl TensorRegression {
    /// `B_h = C_h U_h^T`, `B_w = U_w C_w`.
    pub(crate) fn from_parts(
        basis: &MaskBasis,
        c_h: &Mat<f64>,
        c_w: &[f64],
        intercept: Vec<f64>,
        intercept_kind: Intercept,
        report: FitReport,
    ) -> Self {
        let (u_h, u_w) = (basis.u_h(), basis.u_w());
        let b_h = c_h * u_h.transpose();
        let b_w: Vec<f64> = (0..u_w.nrows()).map(|c| (0..u_w.ncols()).map(|k| u_w[(c, k)] * c_w[k]).sum()).collect();
        let (joints, height) = (b_h.nrows(), b_h.ncols());
        let b_h_t = (0..height).flat_map(|r| (0..joints).map(move |j| (r, j))).map(|(r, j)| b_h[(j, r)]).collect();
        Self::from_coefficients(
            height,
            b_w.len(),
            joints,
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
        b_h_t: Vec<f64>,
        b_w: Vec<f64>,
        intercept: Vec<f64>,
        intercept_kind: Intercept,
        c_h: Mat<f64>,
        c_w: Vec<f64>,
        report: FitReport,
    ) -> Self {
        let cumulative_b_w = prefix_sums(b_w.iter().copied());
        Self { height, width, joints, b_h_t, b_w, cumulative_b_w, intercept, intercept_kind, c_h, c_w, report }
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

    /// `B_h`, J x H.
    pub fn b_h(&self) -> Mat<f64> {
        Mat::from_fn(self.joints, self.height, |j, r| self.b_h_t[r * self.joints + j])
    }

    /// `B_w`, length W, unit norm (the scale of the bilinear form is in `B_h`).
    pub fn b_w(&self) -> &[f64] {
        &self.b_w
    }

    /// The constant term `b` (zeros for [`Intercept::None`]).
    pub fn intercept(&self) -> &[f64] {
        &self.intercept
    }

    /// Which form the model has.
    pub fn intercept_kind(&self) -> Intercept {
        self.intercept_kind
    }

    /// `C_h`, J x P.
    pub fn c_h(&self) -> MatRef<'_, f64> {
        self.c_h.as_ref()
    }

    /// `C_w`, length Q, unit norm.
    pub fn c_w(&self) -> &[f64] {
        &self.c_w
    }

    /// How the fit went.
    pub fn report(&self) -> &FitReport {
        &self.report
    }

    /// Writes `â = B_h (X B_w) + b` into `out` (length J).
    ///
    /// One pass over the mask's words: each row's runs give `X[r, :] B_w` from
    /// the prefix sums of `B_w`, and each non-empty row adds its weight times
    /// the row's column of `B_h`. Empty rows cost one word test each.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask is not H x W.
    ///
    /// # Panics
    /// If `out.len() != J`.
    #[track_caller]
    pub fn predict_into(&self, mask: &Mask, out: &mut [f64]) -> Result<(), TrError> {
        assert_eq!(out.len(), self.joints, "a prediction has {} joints", self.joints);
        check_mask(mask, self.height, self.width, 0)?;
        out.copy_from_slice(&self.intercept);
        let words_per_row = mask.words_per_row().max(1);
        for (row, words) in mask.words().chunks_exact(words_per_row).enumerate() {
            // One pass per row: empty rows yield `None` without a second scan.
            let Some(weight) = row_dot(words, &self.cumulative_b_w) else {
                continue;
            };
            let column = &self.b_h_t[row * self.joints..(row + 1) * self.joints];
            for (o, b) in out.iter_mut().zip(column) {
                *o += weight * b;
            }
        }
        Ok(())
    }

    /// `â = B_h X B_w + b` for one mask.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] if the mask is not H x W.
    pub fn predict(&self, mask: &Mask) -> Result<Vec<f64>, TrError> {
        let mut out = vec![0.0; self.joints];
        self.predict_into(mask, &mut out)?;
        Ok(out)
    }

    /// Predictions for many masks in parallel (rayon): frames x J row-major.
    ///
    /// # Errors
    /// [`TrError::MaskShape`] naming the first mask of the wrong size.
    pub fn predict_batch(&self, masks: &[Mask]) -> Result<Vec<f64>, TrError> {
        let mut out = vec![0.0; masks.len() * self.joints];
        out.par_chunks_mut(self.joints.max(1)).zip(masks.par_iter()).enumerate().try_for_each(
            |(index, (o, mask))| {
                check_mask(mask, self.height, self.width, index)?;
                self.predict_into(mask, o)
            },
        )?;
        Ok(out)
    }
}
