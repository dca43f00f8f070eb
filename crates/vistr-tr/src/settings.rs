//! Fit settings and the fitting pipeline (Tucker compression, then ALS).

use rayon::prelude::*;
use vistr_data::Mask;
use vistr_tensor::ModeRank;

use crate::TrError;
use crate::als::{AlsSettings, BilinearProblem};
use crate::basis::MaskBasis;
use crate::gram::{GramAccumulator, check_shape};
use crate::model::{FitReport, TensorRegression};

/// Whether the model has a constant term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Intercept {
    /// `â = B_h X B_w + b`: the projected frames and the angles are centred
    /// before ALS and `b = mean(a) - C_h mean(V) C_w`. The default: joint angles
    /// have offsets that the paper's form can only absorb through the mask's
    /// mean shape (see `docs/tensor-regression.md` for the comparison).
    #[default]
    Fitted,
    /// The paper's exact form `â = B_h X B_w`.
    None,
}

/// Settings of a tensor-regression fit.
#[derive(Clone, Debug, PartialEq)]
pub struct TrSettings {
    /// The mode-h rank P (default: keep 95% of the energy, as the paper).
    pub rank_h: ModeRank,
    /// The mode-w rank Q (default: keep 95% of the energy).
    pub rank_w: ModeRank,
    /// The ALS loop.
    pub als: AlsSettings,
    /// The constant term.
    pub intercept: Intercept,
}

impl Default for TrSettings {
    fn default() -> Self {
        Self {
            rank_h: ModeRank::Energy(0.95),
            rank_w: ModeRank::Energy(0.95),
            als: AlsSettings::default(),
            intercept: Intercept::default(),
        }
    }
}

impl TrSettings {
    /// Fits the model to masks and their joint angles (`angles`: frames x
    /// `joints`, row-major, any unit; predictions come out in the same unit).
    ///
    /// Two passes over the masks: the Gram matrices, then the projections.
    ///
    /// # Errors
    /// Mismatched mask sizes or angle counts, non-finite angles, too few frames,
    /// all-empty masks, bad settings, or a singular ALS system.
    pub fn fit(&self, masks: &[Mask], angles: &[f64], joints: usize) -> Result<TensorRegression, TrError> {
        self.als.check()?;
        check_targets(masks.len(), angles, joints)?;
        if masks.len() < 2 {
            return Err(TrError::TooFewFrames { got: masks.len(), parameters: 0, needed: 2 });
        }
        let (height, width) = (masks[0].height(), masks[0].width());
        let grams = GramAccumulator::from_masks(height, width, masks)?.finish();
        let basis = MaskBasis::from_grams(&grams, self.rank_h, self.rank_w)?;
        let frames = project_all(&basis, masks)?;
        self.fit_projected(basis, frames, angles, joints)
    }

    /// Fits on frames already projected on `basis` (`frames`: n x P x Q
    /// row-major, as [`MaskBasis::project`] gives them), for callers that stream
    /// masks from disk themselves.
    ///
    /// # Errors
    /// As [`TrSettings::fit`].
    pub fn fit_projected(
        &self,
        basis: MaskBasis,
        mut frames: Vec<f64>,
        angles: &[f64],
        joints: usize,
    ) -> Result<TensorRegression, TrError> {
        self.als.check()?;
        let (p, q) = (basis.rank_h(), basis.rank_w());
        let n = frames.len() / (p * q);
        check_targets(n, angles, joints)?;
        let extra = usize::from(self.intercept == Intercept::Fitted);
        let parameters = joints * p + q - 1 + extra * joints;
        let needed = p.max(q) + extra;
        if n < needed || n * joints < parameters {
            return Err(TrError::TooFewFrames { got: n, parameters, needed: needed.max(parameters.div_ceil(joints)) });
        }
        let mut targets = angles.to_vec();
        let (mean_v, mean_a) = match self.intercept {
            Intercept::Fitted => (center(&mut frames, p * q), center(&mut targets, joints)),
            Intercept::None => (vec![0.0; p * q], vec![0.0; joints]),
        };
        let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints };
        let fit = self.als.solve(&problem)?;
        // b = mean(a) - C_h mean(V) c.
        let v_c: Vec<f64> = (0..p).map(|i| (0..q).map(|k| mean_v[i * q + k] * fit.c_w[k]).sum()).collect();
        let intercept: Vec<f64> =
            (0..joints).map(|j| mean_a[j] - (0..p).map(|i| fit.c_h[(j, i)] * v_c[i]).sum::<f64>()).collect();
        let report = FitReport {
            frames: n,
            rank_h: p,
            rank_w: q,
            kept_share_h: basis.kept_shares().0,
            kept_share_w: basis.kept_shares().1,
            iterations: fit.iterations,
            converged: fit.converged,
            objective: fit.objective.clone(),
        };
        Ok(TensorRegression::from_parts(&basis, &fit.c_h, &fit.c_w, intercept, self.intercept, report))
    }
}

/// Projects every mask (rayon), n x P x Q row-major.
///
/// # Errors
/// [`TrError::MaskShape`] naming the first mask of the wrong size.
pub fn project_all(basis: &MaskBasis, masks: &[Mask]) -> Result<Vec<f64>, TrError> {
    let size = basis.rank_h() * basis.rank_w();
    let mut frames = vec![0.0; masks.len() * size];
    frames
        .par_chunks_mut(size)
        .zip(masks.par_iter())
        .enumerate()
        .try_for_each(|(index, (out, mask))| basis.project_into(mask, index, out))?;
    Ok(frames)
}

/// Checks the angle count and values.
fn check_targets(frames: usize, angles: &[f64], joints: usize) -> Result<(), TrError> {
    if joints == 0 {
        return Err(TrError::NoJoints);
    }
    if angles.len() != frames * joints {
        return Err(TrError::AngleCount { masks: frames, angles: angles.len(), joints });
    }
    if let Some(i) = angles.iter().position(|a| !a.is_finite()) {
        return Err(TrError::NonFinite { what: "the joint angles", frame: i / joints, joint: i % joints });
    }
    Ok(())
}

/// Subtracts the column means of an n x `width` row-major array; returns them.
fn center(data: &mut [f64], width: usize) -> Vec<f64> {
    let n = data.len() / width;
    let mut mean = vec![0.0; width];
    for row in data.chunks(width) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    for row in data.chunks_mut(width) {
        for (v, m) in row.iter_mut().zip(&mean) {
            *v -= m;
        }
    }
    mean
}

/// Checks that a mask matches a model's size (shared with prediction).
pub(crate) fn check_mask(mask: &Mask, height: usize, width: usize, index: usize) -> Result<(), TrError> {
    check_shape(mask, height, width, index)
}
