//! Fit settings and the fitting pipeline (Tucker compression, then ALS).

use rayon::prelude::*;
use vistr_data::{Angles, Mask};
use vistr_tensor::ModeRank;

use crate::TrError;
use crate::als::{AlsSettings, BilinearProblem, check_terms};
use crate::basis::MaskBasis;
use crate::gram::GramAccumulator;
use crate::model::{FitReport, Intercept, TensorRegression};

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
    /// R, the number of bilinear terms: `â = sum_{r < R} B_h^r X B_w^r + b`
    /// (default 1, the paper's model). At most `min(Q, J P)`; `R = Q` (with
    /// `Q <= J P`) is unrestricted linear regression on the projected frames.
    pub terms: usize,
}

impl Default for TrSettings {
    fn default() -> Self {
        Self {
            rank_h: ModeRank::Energy(0.95),
            rank_w: ModeRank::Energy(0.95),
            als: AlsSettings::default(),
            intercept: Intercept::default(),
            terms: 1,
        }
    }
}

impl TrSettings {
    /// Checks every setting that does not depend on the data, before any is
    /// read: the ALS settings, `terms >= 1`, a fixed rank of at least 1, an
    /// energy share in (0, 1], and `terms` within a fixed mode-w rank.
    ///
    /// # Errors
    /// [`TrError::Setting`] naming the first bad setting (with its value),
    /// [`TrError::TermsAboveRankW`] for `terms > Q` with `rank_w =
    /// ModeRank::Fixed(Q)`.
    pub fn check(&self) -> Result<CheckedTrSettings, TrError> {
        self.als.check()?;
        if self.terms == 0 {
            return Err(TrError::Setting { name: "terms", value: 0.0, reason: "must be at least 1" });
        }
        check_rank("rank_h", self.rank_h)?;
        check_rank("rank_w", self.rank_w)?;
        if let ModeRank::Fixed(rank_w) = self.rank_w
            && self.terms > rank_w
        {
            return Err(TrError::TermsAboveRankW { terms: self.terms, rank_w });
        }
        Ok(CheckedTrSettings(self.clone()))
    }
}

/// Refuses a rank rule that no data can satisfy.
fn check_rank(name: &'static str, rank: ModeRank) -> Result<(), TrError> {
    match rank {
        ModeRank::Fixed(0) => Err(TrError::Setting { name, value: 0.0, reason: "a fixed rank must be at least 1" }),
        ModeRank::Energy(share) if !(share > 0.0 && share <= 1.0) => {
            Err(TrError::Setting { name, value: share, reason: "an energy share must be in (0, 1]" })
        }
        _ => Ok(()),
    }
}

/// Settings that passed [`TrSettings::check`]; they fit models.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckedTrSettings(TrSettings);

impl CheckedTrSettings {
    /// The settings.
    pub fn settings(&self) -> &TrSettings {
        &self.0
    }

    /// Fits the model to masks and their joint angles (one frame of `angles`
    /// a mask, any unit; predictions come out in the same unit).
    ///
    /// Two passes over the masks: the Gram matrices, then the projections.
    ///
    /// # Errors
    /// Mismatched mask sizes or angle counts, non-finite angles, too few frames,
    /// all-empty masks, a rank the masks do not have, `terms` above
    /// `min(Q, J P)` ([`TrError::TooManyTerms`]), or a singular ALS system.
    pub fn fit(&self, masks: &[Mask], angles: &Angles) -> Result<TensorRegression, TrError> {
        check_targets(masks.len(), angles)?;
        if masks.len() < 2 {
            return Err(TrError::TooFewFrames { got: masks.len(), parameters: 0, needed: 2 });
        }
        let (height, width) = (masks[0].height(), masks[0].width());
        let grams = GramAccumulator::from_masks(height, width, masks)?.finish();
        let basis = MaskBasis::from_grams(&grams, self.0.rank_h, self.0.rank_w)?;
        let frames = project_all(&basis, masks)?;
        self.fit_projected(basis, frames, angles)
    }

    /// Fits on frames already projected on `basis` (`frames`: n x P x Q
    /// row-major, as [`MaskBasis::project`] gives them), for callers that stream
    /// masks from disk themselves.
    ///
    /// # Errors
    /// As [`CheckedTrSettings::fit`].
    pub fn fit_projected(
        &self,
        basis: MaskBasis,
        mut frames: Vec<f64>,
        angles: &Angles,
    ) -> Result<TensorRegression, TrError> {
        let settings = &self.0;
        let (p, q, terms) = (basis.rank_h(), basis.rank_w(), settings.terms);
        let n = frames.len() / (p * q);
        check_targets(n, angles)?;
        let joints = angles.joints();
        check_terms(terms, p, q, joints)?;
        let extra = usize::from(settings.intercept == Intercept::Fitted);
        // The J x P x Q coefficient tensor of R terms is a (J P) x Q matrix of
        // rank R: R (J P + Q - R) free parameters (J P + Q - 1 for R = 1).
        let parameters = terms * (joints * p + q - terms) + extra * joints;
        let needed = (terms * p).max(q) + extra;
        if n < needed || n * joints < parameters {
            return Err(TrError::TooFewFrames { got: n, parameters, needed: needed.max(parameters.div_ceil(joints)) });
        }
        let mut targets = angles.as_slice().to_vec();
        let (mean_v, mean_a) = match settings.intercept {
            Intercept::Fitted => (center(&mut frames, p * q), center(&mut targets, joints)),
            Intercept::None => (vec![0.0; p * q], vec![0.0; joints]),
        };
        let problem = BilinearProblem { frames: &frames, targets: &targets, p, q, joints };
        let fit = settings.als.solve_terms(&problem, terms)?;
        // b = mean(a) - sum_r C_h^r mean(V) c^r: the coefficient tensor applied
        // to the mean frame.
        let coefficients = fit.coefficients();
        let intercept: Vec<f64> = (0..joints)
            .map(|j| mean_a[j] - (0..p * q).map(|ia| coefficients[(j, ia)] * mean_v[ia]).sum::<f64>())
            .collect();
        let report = FitReport {
            frames: n,
            rank_h: p,
            rank_w: q,
            terms,
            kept_share_h: basis.kept_shares().0,
            kept_share_w: basis.kept_shares().1,
            iterations: fit.iterations,
            converged: fit.converged,
            objective: fit.objective.clone(),
        };
        Ok(TensorRegression::from_parts(&basis, &fit.c_h, &fit.c_w, intercept, settings.intercept, report))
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
fn check_targets(frames: usize, angles: &Angles) -> Result<(), TrError> {
    let joints = angles.joints();
    if angles.frames() != frames {
        return Err(TrError::AngleCount { masks: frames, frames: angles.frames() });
    }
    if let Some(i) = angles.as_slice().iter().position(|a| !a.is_finite()) {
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
