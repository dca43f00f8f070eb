//! Fitting a detector on nominal runs, with honest (cross-fitted) residuals.
//!
//! Residuals of frames the estimator was fitted on are smaller than the ones
//! it will see live, so a residual model fitted on them is over-confident and
//! raises too many false alarms. So:
//!
//! 1. **Cross-fitted residuals.** Each fit run's residuals come from an
//!    estimator fitted on the *other* runs; the detector's own estimator is
//!    then fitted on all of them.
//! 2. **Residual model** (MVGP or i.i.d.) fitted on those residuals, brought
//!    onto one grid by truncation to the shortest run (`vistr_gp::unify_lengths`);
//!    its prior mean is their per-frame mean, and the MVGP's predictive
//!    variance accounts for that mean being estimated from `N` cycles.
//! 3. **Calibration statistics**, leave one run out: run `i`'s statistics come
//!    from a residual model fitted without run `i`. (A run's deviation from a
//!    mean that includes it is shrunk by about `(N − 1)/N`; a threshold
//!    calibrated on such deviations would give about twice the intended
//!    false-alarm rate on new data.) The calibrated threshold is their
//!    empirical `1 − α` quantile.

use std::time::Instant;

use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vistr_gp::{MeanUncertainty, MvgpSettings, OneStepConfig, UnifySettings, Window, unify_lengths};

use crate::accumulate::Accumulation;
use crate::cycle::CycleModel;
use crate::detector::{Detector, DetectorParts, ModelInfo};
use crate::error::{DetectError, Result};
use crate::estimator::{EstimatorFit, EstimatorSettings, ResidualSource, TrainingRun};
use crate::metrics::estimate_errors_deg;
use crate::residuals::{ResidualKind, Residuals};
use crate::threshold::{Threshold, ThresholdRule};

/// How to fit a detector.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorSettings {
    /// The state estimator and its settings.
    pub estimator: EstimatorSettings,
    /// Where the residual model's estimates come from; `None`: the
    /// estimator's own choice ([`EstimatorSettings::default_source`]).
    pub residual_source: Option<ResidualSource>,
    /// MVGP (the method) or i.i.d. (the baseline).
    pub residuals: ResidualKind,
    /// The MVGP's maximum-likelihood fit.
    pub mvgp: MvgpSettings,
    /// The MVGP's conditioning set (default: every earlier frame of the cycle).
    pub window: Window,
    /// Whether `Ω̂` includes the uncertainty of the estimated prior mean.
    pub mean_uncertainty: MeanUncertainty,
    /// The tested statistic: each frame's `g_t` (the paper's), or evidence
    /// accumulated over frames.
    pub accumulation: Accumulation,
    /// The threshold rule.
    pub threshold: ThresholdRule,
    /// The target false-alarm rate per frame (the paper's 0.005).
    pub alpha: f64,
    /// How runs of different lengths are brought onto one grid.
    pub unify: UnifySettings,
    /// Masks with fewer than `min` x the fewest, or more than `max` x the
    /// most foreground pixels seen in the fit runs are implausible.
    pub plausible_pixels: (f64, f64),
}

impl Default for DetectorSettings {
    fn default() -> Self {
        Self {
            estimator: EstimatorSettings::default(),
            residual_source: None,
            residuals: ResidualKind::Mvgp,
            mvgp: MvgpSettings::default(),
            window: Window::All,
            mean_uncertainty: MeanUncertainty::Include,
            accumulation: Accumulation::PerFrame,
            threshold: ThresholdRule::Calibrated,
            alpha: 0.005,
            unify: UnifySettings::default(),
            plausible_pixels: (0.5, 1.5),
        }
    }
}

/// A long step of the fit, for progress bars.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitStage {
    /// Estimator fits: one per cross-fit fold and one on all runs, or one
    /// for a hold-out split ([`EstimatorSettings::fits`]).
    Estimator,
    /// The residual model on all runs.
    ResidualModel,
    /// Leave-one-run-out residual models for the calibration statistics.
    Calibration,
}

/// What the fit did and measured, kept in the model file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// The fit runs' ids.
    pub fit_runs: Vec<String>,
    /// Their frames.
    pub frames: usize,
    /// The residual model's grid `T` (the shortest run).
    pub grid_frames: usize,
    /// The estimator, in words.
    pub estimator: String,
    /// The residual model, in words.
    pub residuals: String,
    /// How the residual model's estimates were obtained, in words.
    #[serde(default)]
    pub residual_source: String,
    /// Per joint, RMSE of the out-of-sample estimates (the ones the residual
    /// model is fitted on), degrees.
    pub out_of_fold_rmse_deg: Vec<f64>,
    /// Per joint, MAE of the out-of-sample estimates, degrees.
    pub out_of_fold_mae_deg: Vec<f64>,
    /// Per joint, RMSE of the deployed estimator on its own training runs (in sample), degrees.
    pub in_sample_rmse_deg: Vec<f64>,
    /// Per joint, MAE in sample, degrees.
    pub in_sample_mae_deg: Vec<f64>,
    /// `Σ` of the residual model, in degrees².
    pub sigma_deg2: Vec<Vec<f64>>,
    /// Seconds spent: estimator cross-fit, residual model, calibration.
    pub seconds: [f64; 3],
}

impl DetectorSettings {
    /// Fits a detector on nominal `runs` of the cell `info`.
    ///
    /// `progress(stage, done, total)` reports the long steps.
    ///
    /// # Errors
    /// Fewer than 3 runs, runs that disagree with `info`, bad settings, or a
    /// failing fit; messages name the run.
    pub fn fit(
        &self,
        info: ModelInfo,
        runs: &[TrainingRun],
        progress: &(dyn Fn(FitStage, usize, usize) + Sync),
    ) -> Result<Detector> {
        let j = info.joints.len();
        self.check(&info, runs)?;
        let started = Instant::now();
        let source = self.residual_source.unwrap_or_else(|| self.estimator.default_source());
        let fitted = self
            .estimator
            .fit_for_residuals(runs, j, source, &|done, total| progress(FitStage::Estimator, done, total))?;
        let estimated = started.elapsed().as_secs_f64();
        self.fit_on_estimates(info, runs, fitted, estimated, progress)
    }

    /// Fits the residual model and the threshold on an estimator already
    /// fitted on `runs` (so several residual models can share one estimator
    /// fit; `self.residual_source` is then unused); `estimated` (seconds) is
    /// recorded in the summary.
    ///
    /// # Errors
    /// As [`DetectorSettings::fit`], and estimates that do not match the runs.
    pub fn fit_on_estimates(
        &self,
        info: ModelInfo,
        runs: &[TrainingRun],
        fitted: EstimatorFit,
        estimated: f64,
        progress: &(dyn Fn(FitStage, usize, usize) + Sync),
    ) -> Result<Detector> {
        self.check(&info, runs)?;
        let j = info.joints.len();
        let matches = |e: &[Option<Vec<f64>>]| {
            e.len() == runs.len()
                && e.iter().zip(runs).all(|(e, r)| e.as_ref().is_none_or(|e| e.len() == r.reported.len()))
        };
        if !matches(&fitted.out_of_sample) || !matches(&fitted.in_sample) {
            return Err(DetectError::InvalidData("the fitted estimates do not match the fit runs".into()));
        }
        let modelled_runs = fitted.out_of_sample_runs(runs);
        if modelled_runs.len() < 3 {
            return Err(DetectError::InvalidData(format!(
                "the residual model needs out-of-sample estimates of at least 3 fit runs, got {}",
                modelled_runs.len()
            )));
        }

        let residuals: Vec<Mat<f64>> = modelled_runs
            .iter()
            .map(|(run, estimate)| Mat::from_fn(run.frames(), j, |t, c| run.reported[t * j + c] - estimate[t * j + c]))
            .collect();
        let unified = unify_lengths(&residuals, &self.unify)
            .map_err(|e| DetectError::InvalidData(format!("fit runs of different lengths: {e}")))?;
        let estimates: Vec<&[f64]> = modelled_runs.iter().map(|&(_, e)| e).collect();
        let cycle = CycleModel::fit(&estimates, j)?;
        let longest = modelled_runs.iter().map(|(r, _)| r.frames()).max().unwrap_or(0);
        let horizon = longest.max(cycle.nominal_length) + cycle.search;
        let config = OneStepConfig {
            window: self.window,
            mean_uncertainty: self.mean_uncertainty,
            extra_frames: horizon - unified.frames,
        };

        progress(FitStage::ResidualModel, 0, 1);
        let t0 = Instant::now();
        let model = Residuals::fit(self.residuals, &unified.replications, &self.mvgp, config)?;
        progress(FitStage::ResidualModel, 1, 1);
        let modelled = t0.elapsed().as_secs_f64();

        let t0 = Instant::now();
        let statistics = self.calibration_statistics(&unified.replications, &residuals, config, progress)?;
        let threshold = Threshold::choose(self.threshold, self.alpha, j, &statistics)?;
        let calibrated = t0.elapsed().as_secs_f64();

        let pixels: Vec<u64> = runs.iter().flat_map(|r| r.masks.iter().map(|m| m.count_ones() as u64)).collect();
        let (fewest, most) = (pixels.iter().copied().min().unwrap_or(0), pixels.iter().copied().max().unwrap_or(0));
        let plausible_pixels = (
            ((fewest as f64 * self.plausible_pixels.0).floor() as u64).max(1),
            (most as f64 * self.plausible_pixels.1).ceil() as u64,
        );

        let (out_rmse, out_mae) = estimate_errors_deg(&modelled_runs, j);
        let (in_rmse, in_mae) = estimate_errors_deg(&fitted.in_sample_runs(runs), j);
        let sigma = model.sigma();
        let summary = FitSummary {
            fit_runs: runs.iter().map(|r| r.id.clone()).collect(),
            frames: runs.iter().map(TrainingRun::frames).sum(),
            grid_frames: unified.frames,
            estimator: fitted.estimator.describe(),
            residual_source: fitted.source.describe(runs.len()),
            residuals: model.describe(),
            out_of_fold_rmse_deg: out_rmse,
            out_of_fold_mae_deg: out_mae,
            in_sample_rmse_deg: in_rmse,
            in_sample_mae_deg: in_mae,
            sigma_deg2: (0..j).map(|a| (0..j).map(|b| sigma[(a, b)].to_degrees().to_degrees()).collect()).collect(),
            seconds: [estimated, modelled, calibrated],
        };
        Detector::from_parts(DetectorParts {
            info,
            estimator: fitted.estimator,
            residuals: model,
            accumulation: self.accumulation,
            threshold,
            cycle,
            plausible_pixels,
            summary,
        })
    }

    fn check(&self, info: &ModelInfo, runs: &[TrainingRun]) -> Result<()> {
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return Err(DetectError::InvalidSetting {
                name: "alpha",
                value: self.alpha.to_string(),
                reason: "must lie strictly between 0 and 1",
            });
        }
        if self.accumulation.check().is_err() {
            return Err(DetectError::InvalidSetting {
                name: "accumulation",
                value: format!("{:?}", self.accumulation),
                reason: "MEWMA lambda must lie in (0, 1], CUSUM k must be finite and >= 0",
            });
        }
        let (lo, hi) = self.plausible_pixels;
        if !((0.0..=1.0).contains(&lo) && hi >= 1.0 && hi.is_finite()) {
            return Err(DetectError::InvalidSetting {
                name: "plausible_pixels",
                value: format!("{lo}..{hi}"),
                reason: "needs 0 <= min <= 1 <= max",
            });
        }
        if runs.len() < 3 {
            return Err(DetectError::InvalidData(format!(
                "a detector needs at least 3 nominal fit runs (cross-fitting, then leave-one-run-out calibration), got {}",
                runs.len()
            )));
        }
        for run in runs {
            if let Some((k, m)) =
                run.masks.iter().enumerate().find(|(_, m)| (m.height(), m.width()) != (info.height, info.width))
            {
                return Err(DetectError::InvalidData(format!(
                    "fit run {}, frame {k}: the mask is {} x {}, the cell's are {} x {}",
                    run.id,
                    m.height(),
                    m.width(),
                    info.height,
                    info.width
                )));
            }
        }
        Ok(())
    }

    /// Run `i`'s tested statistics (one-step, accumulated as `self.accumulation`
    /// says) under a residual model fitted without run `i`.
    fn calibration_statistics(
        &self,
        unified: &[Mat<f64>],
        residuals: &[Mat<f64>],
        config: OneStepConfig,
        progress: &(dyn Fn(FitStage, usize, usize) + Sync),
    ) -> Result<Vec<f64>> {
        let n = unified.len();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let per_run = (0..n)
            .into_par_iter()
            .map(|left_out| {
                let others: Vec<Mat<f64>> =
                    unified.iter().enumerate().filter(|&(k, _)| k != left_out).map(|(_, r)| r.clone()).collect();
                let model = Residuals::fit(self.residuals, &others, &self.mvgp, config)?;
                let mut predictor = model.predictor()?;
                let run = &residuals[left_out];
                let j = run.ncols();
                let sigma_inverse = model.sigma_inverse()?;
                let mut accumulator = self.accumulation.start(j);
                let (mut row, mut e, mut parts) = (vec![0.0; j], vec![0.0; j], vec![0.0; j]);
                let mut statistics = Vec::with_capacity(run.nrows());
                for t in 0..run.nrows() {
                    for (c, x) in row.iter_mut().enumerate() {
                        *x = run[(t, c)];
                    }
                    let prediction = predictor.predict()?;
                    predictor.step(&row)?;
                    for ((e, r), m) in e.iter_mut().zip(&row).zip(&prediction.mean) {
                        *e = r - m;
                    }
                    statistics.push(accumulator.update(&e, prediction.omega, &sigma_inverse, &mut parts));
                }
                progress(FitStage::Calibration, done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, n);
                Ok(statistics)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(per_run.concat())
    }
}
