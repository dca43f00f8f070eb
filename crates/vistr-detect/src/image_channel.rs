//! The image-space channel: the mask's compressed coefficients against their
//! nominal model at the phase tracked from vision.
//!
//! A replay keeps the reported angles nominal, so the joint-space test sees
//! the attack only through the estimator's J-dimensional projection of the
//! mask (and its gain on an off-nominal pose is well below 1). This channel
//! tests `z_t = vec(U_hᵀ X_t U_w)` (`K = P·Q` Tucker coefficients of the fit
//! runs' masks) against a [`PhaseIndexed`] model of `z` by phase: every pixel
//! the attack moves contributes. Its innovations are standardized per
//! coefficient and tested in the identity metric (the `K x K` correlation,
//! estimated from a few thousand heavy-tailed frames, whitens tracker noise
//! more than it helps), accumulated as the joint-space test is (CUSUM with
//! `k = k_unit·√K` by default), and calibrated leave one run out on the fit
//! runs, with the basis, the phase template and the model all refitted
//! without the run they score.
//!
//! The detector raises an alarm when either channel exceeds its threshold,
//! each calibrated at `α/2` (a union bound: at most `α` together).

use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vistr_data::{Mask, StoredMatrix};
use vistr_gp::gaussian::{PhaseIndexed, PhaseSettings};
use vistr_tr::{GramAccumulator, MaskBasis, ModeRank, project_all};

use crate::accumulate::{Accumulation, Accumulator};
use crate::error::{FitDataError, Inconsistency, Result, SettingsError};
use crate::threshold::{Threshold, ThresholdRule};

/// How the image-space channel is fitted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageChannelSettings {
    /// The share of the mask energy the mode-h and mode-w bases keep (the
    /// tensor regression's rule, 0.95).
    pub energy: f64,
    /// The CUSUM reference value per `√K` (`k = k_unit·√K`, the length of a
    /// shift of `k_unit` spreads in every coefficient); `None` tests each
    /// frame on its own.
    pub cusum_k_unit: Option<f64>,
    /// The phase-indexed model of the coefficients.
    pub phase: PhaseSettings,
}

impl Default for ImageChannelSettings {
    /// 95 % of the energy, a CUSUM with `k = √K / 2`, the joint-space phase model's settings.
    fn default() -> Self {
        Self { energy: 0.95, cusum_k_unit: Some(0.5), phase: PhaseSettings::default() }
    }
}

/// The fitted channel (part of a model file).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImageChannel {
    /// `U_h`, H x P.
    u_h: StoredMatrix,
    /// `U_w`, W x Q.
    u_w: StoredMatrix,
    /// The mode Gram matrices' eigenvalues, decreasing (what the ranks kept).
    energies: (Vec<f64>, Vec<f64>),
    /// The nominal coefficients by phase.
    model: PhaseIndexed,
    /// How the innovations are accumulated.
    accumulation: Accumulation,
    /// When the channel raises an alarm.
    threshold: Threshold,
}

/// What fitting the channel needs: per fit run its masks, and the phases its
/// frames were tracked to, along the deployed template and along each
/// leave-one-run-out template.
pub struct ImageFitData<'a> {
    /// Per run, its masks (as the estimator saw them, cleaned or not).
    pub masks: &'a [&'a [Mask]],
    /// Per run, each frame's phase along the deployed template.
    pub phases: &'a [Vec<usize>],
    /// `fold_phases[i][k]`: run `k`'s phases along the template fitted without run `i`.
    pub fold_phases: &'a [&'a [Vec<usize>]],
    /// The number of phases of the deployed template.
    pub phase_count: usize,
    /// The number of phases of each leave-one-run-out template.
    pub fold_phase_counts: &'a [usize],
}

impl ImageChannelSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// An energy share outside (0, 1], a negative or non-finite CUSUM `k` per `√K`, or
    /// bad settings of the coefficients' phase-indexed model.
    pub fn check(&self) -> std::result::Result<(), SettingsError> {
        if !(self.energy > 0.0 && self.energy <= 1.0) {
            return Err(SettingsError::out_of_range("image.energy", self.energy, "must lie in (0, 1]"));
        }
        if let Some(k) = self.cusum_k_unit
            && !(k >= 0.0 && k.is_finite())
        {
            return Err(SettingsError::out_of_range("image.cusum_k_unit", k, "must be finite and >= 0"));
        }
        self.phase.check().map_err(SettingsError::Residuals)?;
        Ok(())
    }

    /// Fits the channel and calibrates its threshold at `alpha` (rule `rule`).
    ///
    /// # Errors
    /// Fewer than 3 runs, masks of different sizes, all-empty masks, a bad
    /// energy share, or too few calibration frames for `alpha`.
    ///
    /// # Panics
    /// If `data` holds phases for another number of runs than masks.
    pub fn fit(&self, data: &ImageFitData<'_>, rule: ThresholdRule, alpha: f64) -> Result<ImageChannel> {
        let n = data.masks.len();
        self.check()?;
        if n < 3 {
            return Err(FitDataError::TooFew { what: "runs for the image channel", need: 3, got: n }.into());
        }
        assert!(
            data.phases.len() == n && data.fold_phases.len() == n && data.fold_phase_counts.len() == n,
            "the image channel needs every run's phases and leave-one-run-out phases"
        );
        let (height, width) = (data.masks[0][0].height(), data.masks[0][0].width());
        let grams = data
            .masks
            .par_iter()
            .map(|m| GramAccumulator::from_masks(height, width, m))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let basis_without = |left_out: Option<usize>| -> Result<MaskBasis> {
            let mut kept = grams.iter().enumerate().filter(|&(k, _)| Some(k) != left_out).map(|(_, g)| g);
            let mut total = kept.next().expect("at least 3 runs").clone();
            kept.for_each(|g| total.merge(g));
            let rank = ModeRank::Energy(self.energy);
            Ok(MaskBasis::from_grams(&total.finish(), rank, rank)?)
        };

        // Leave one run out: basis, model and phases all refitted without run i.
        let per_run = (0..n)
            .into_par_iter()
            .map(|left_out| -> Result<Vec<f64>> {
                let basis = basis_without(Some(left_out))?;
                let coefficients =
                    data.masks.iter().map(|m| project_all(&basis, m)).collect::<std::result::Result<Vec<_>, _>>()?;
                let k = basis.rank_h() * basis.rank_w();
                let phases = &data.fold_phases[left_out];
                let cycles: Vec<Mat<f64>> = (0..n)
                    .filter(|&r| r != left_out)
                    .map(|r| by_phase(&coefficients[r], k, &phases[r], data.fold_phase_counts[left_out]))
                    .collect();
                let model = self.phase.check()?.fit(&cycles)?;
                Ok(standardized_run(&model, &coefficients[left_out], k, &phases[left_out]))
            })
            .collect::<Result<Vec<_>>>()?;

        let basis = basis_without(None)?;
        let k = basis.rank_h() * basis.rank_w();
        let accumulation = match self.cusum_k_unit {
            Some(unit) => Accumulation::Cusum { k: unit * (k as f64).sqrt() },
            None => Accumulation::PerFrame,
        };
        let identity = identity(k);
        let mut accumulator = accumulation.start(k);
        let mut parts = vec![0.0; k];
        let mut statistics = Vec::new();
        for innovations in &per_run {
            for u in innovations.chunks_exact(k) {
                statistics.push(accumulator.update(u, &identity, &mut parts));
            }
        }
        let threshold = Threshold::choose(rule, alpha, k, &statistics)?;

        let coefficients =
            data.masks.iter().map(|m| project_all(&basis, m)).collect::<std::result::Result<Vec<_>, _>>()?;
        let cycles: Vec<Mat<f64>> =
            (0..n).map(|r| by_phase(&coefficients[r], k, &data.phases[r], data.phase_count)).collect();
        let model = self.phase.check()?.fit(&cycles)?;
        let stored = |m: faer::MatRef<'_, f64>| StoredMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)]);
        let energies = (basis.energies_h().to_vec(), basis.energies_w().to_vec());
        Ok(ImageChannel {
            u_h: stored(basis.u_h()),
            u_w: stored(basis.u_w()),
            energies,
            model,
            accumulation,
            threshold,
        })
    }
}

impl ImageChannel {
    /// `K = P·Q`, the number of tested coefficients.
    pub fn coefficients(&self) -> usize {
        self.u_h.cols() * self.u_w.cols()
    }

    /// `(P, Q)`.
    pub fn ranks(&self) -> (usize, usize) {
        (self.u_h.cols(), self.u_w.cols())
    }

    /// The mask size `(H, W)` it projects.
    pub fn mask_size(&self) -> (usize, usize) {
        (self.u_h.rows(), self.u_w.rows())
    }

    /// The nominal model of the coefficients by phase.
    pub fn model(&self) -> &PhaseIndexed {
        &self.model
    }

    /// How its innovations are accumulated.
    pub fn accumulation(&self) -> Accumulation {
        self.accumulation
    }

    /// Its threshold.
    pub fn threshold(&self) -> &Threshold {
        &self.threshold
    }

    /// Checks that the parts agree.
    ///
    /// # Errors
    /// What disagrees.
    pub fn check(&self) -> std::result::Result<(), Inconsistency> {
        if self.model.mean(0).len() != self.coefficients() {
            let (got, expected) = (self.model.mean(0).len(), self.coefficients());
            return Err(Inconsistency::Count {
                what: "the image model's coefficients (the bases' P x Q)",
                got,
                expected,
            });
        }
        if self.u_h.has_non_finite() || self.u_w.has_non_finite() || !self.threshold.value.is_finite() {
            return Err(Inconsistency::NonFinite { what: "the image channel's bases or threshold" });
        }
        Ok(self.accumulation.check()?)
    }

    /// What a stream needs to test frames: the projection and an accumulator.
    ///
    /// # Errors
    /// Bases that are not orthonormal or disagree with their energies.
    pub(crate) fn runtime(&self) -> Result<ImageRuntime> {
        let to_mat = |m: &StoredMatrix| Mat::from_fn(m.rows(), m.cols(), |i, j| m.get(i, j));
        let (eh, ew) = self.energies.clone();
        let basis = MaskBasis::from_factors(to_mat(&self.u_h), to_mat(&self.u_w), eh, ew)?;
        Ok(ImageRuntime { basis, identity: identity(self.coefficients()) })
    }

    /// In words, for summaries.
    pub fn describe(&self) -> String {
        let (p, q) = self.ranks();
        format!(
            "image channel: K = {p} x {q} = {} mask coefficients by phase ({} phases), {}, threshold {:.3} at alpha {}",
            self.coefficients(),
            self.model.phases(),
            self.accumulation.describe(),
            self.threshold.value,
            self.threshold.alpha
        )
    }
}

/// The per-detector parts of the channel that are derived, not stored.
#[derive(Clone, Debug)]
pub(crate) struct ImageRuntime {
    basis: MaskBasis,
    identity: Vec<f64>,
}

/// One stream's state in the channel.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct ImageStream {
    accumulator: Accumulator,
    coefficients: Vec<f64>,
    parts: Vec<f64>,
}

impl ImageStream {
    pub(crate) fn new(channel: &ImageChannel) -> Self {
        let k = channel.coefficients();
        Self { accumulator: channel.accumulation.start(k), coefficients: vec![0.0; k], parts: vec![0.0; k] }
    }

    /// The channel's statistic for `mask` at `phase`, or `None` if the mask does not fit the bases.
    pub(crate) fn observe(
        &mut self,
        channel: &ImageChannel,
        runtime: &ImageRuntime,
        mask: &Mask,
        phase: usize,
    ) -> Option<f64> {
        runtime.basis.project_into(mask, 0, &mut self.coefficients).ok()?;
        let u = standardized_frame(&channel.model, &self.coefficients, phase);
        Some(self.accumulator.update(&u, &runtime.identity, &mut self.parts))
    }

    /// Forgets the accumulated evidence (after a long gap).
    pub(crate) fn reset(&mut self) {
        self.accumulator.reset();
    }
}

fn identity(k: usize) -> Vec<f64> {
    let mut m = vec![0.0; k * k];
    (0..k).for_each(|i| m[i * k + i] = 1.0);
    m
}

/// `(z − m(p)) / sd(p)`, per coefficient.
fn standardized_frame(model: &PhaseIndexed, z: &[f64], phase: usize) -> Vec<f64> {
    let p = phase.min(model.phases() - 1);
    z.iter().zip(model.mean(p)).zip(model.sd(p)).map(|((z, m), s)| (z - m) / s).collect()
}

/// A run's standardized coefficients, frames x K row-major.
fn standardized_run(model: &PhaseIndexed, coefficients: &[f64], k: usize, phases: &[usize]) -> Vec<f64> {
    coefficients.chunks_exact(k).zip(phases).flat_map(|(z, &p)| standardized_frame(model, z, p)).collect()
}

/// A run's coefficients by phase (`count x K`): each phase takes the first
/// frame tracked to it, a phase no frame reached the nearest one's (as the
/// joint-space residuals, `fit::by_phase`).
fn by_phase(coefficients: &[f64], k: usize, phases: &[usize], count: usize) -> Mat<f64> {
    let frames = crate::phase::first_frame_per_phase(phases, count);
    Mat::from_fn(count, k, |p, c| coefficients[frames[p] * k + c])
}
