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
//!    from a residual model fitted without run `i`; the runs are streamed back
//!    to back through one accumulator, as a live stream carries its evidence
//!    from cycle to cycle. (A run's deviation from a
//!    mean that includes it is shrunk by about `(N − 1)/N`; a threshold
//!    calibrated on such deviations would give about twice the intended
//!    false-alarm rate on new data.) The calibrated threshold is their
//!    empirical `1 − α` quantile.

use std::time::Instant;

use faer::Mat;
use rayon::prelude::*;
use vistr_data::Angles;
use vistr_gp::unify_lengths;

use crate::bootstrap::{self, CycleScorer};
use crate::cycle::CycleModel;
use crate::detector::{Detector, DetectorParts, ModelInfo, PhaseSource};
use crate::error::{FitDataError, Result};
use crate::estimator::{EstimatorFit, TrainingRun};
use crate::image_channel::ImageFitData;
use crate::phase::PhaseTemplate;
use crate::predictor::{ResidualPredictor, standardized};
use crate::residuals::{ResidualFit, Residuals};
use crate::settings::{CheckedDetectorSettings, DetectorSettings, ResidualSettings, ThresholdSettings};
use crate::summary::{FitSummary, estimate_errors_deg};
use crate::threshold::{Threshold, ThresholdRule};

/// A long step of the fit, for progress bars.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitStage {
    /// Estimator fits: one per cross-fit fold and one on all runs, or one
    /// for a hold-out split ([`crate::EstimatorSettings::fits`]).
    Estimator,
    /// The residual model on all runs.
    ResidualModel,
    /// Leave-one-run-out residual models for the calibration statistics.
    Calibration,
    /// Refits of the residual model on simulated cycles for the bootstrap threshold.
    Bootstrap,
}

/// `progress(stage, done, total)`: what a fit reports of its long steps.
pub type FitProgress<'a> = dyn Fn(FitStage, usize, usize) + Sync + 'a;

impl DetectorSettings {
    /// Checks the settings ([`DetectorSettings::check`]) and fits a detector
    /// ([`CheckedDetectorSettings::fit`]).
    ///
    /// # Errors
    /// As those two.
    pub fn fit(&self, info: ModelInfo, runs: &[TrainingRun], progress: &FitProgress<'_>) -> Result<Detector> {
        self.check()?.fit(info, runs, progress)
    }
}

impl CheckedDetectorSettings {
    /// Fits a detector on nominal `runs` of the cell `info`.
    ///
    /// `progress(stage, done, total)` reports the long steps.
    ///
    /// # Errors
    /// Fewer than 3 runs, runs that disagree with `info`, or a failing fit;
    /// errors name the run.
    pub fn fit(&self, info: ModelInfo, runs: &[TrainingRun], progress: &FitProgress<'_>) -> Result<Detector> {
        let j = info.joints.len();
        check_data(&info, runs)?;
        let started = Instant::now();
        let cleaned: Vec<TrainingRun>;
        let runs = if self.cleanup.is_none() {
            runs
        } else {
            cleaned = runs.par_iter().map(|r| r.cleaned(&self.cleanup)).collect();
            &cleaned
        };
        let source = self.residual_source.unwrap_or_else(|| self.estimator.default_source());
        let fitted = self
            .estimator
            .fit_for_residuals(runs, j, source, &|done, total| progress(FitStage::Estimator, done, total))?;
        let estimated = started.elapsed().as_secs_f64();
        self.fit_after_estimator(info, runs, fitted, estimated, progress)
    }

    /// Fits the residual model and the threshold on an estimator already
    /// fitted on `runs` (so several residual models can share one estimator
    /// fit; `self.residual_source` is then unused); `estimated` (seconds) is
    /// recorded in the summary. With a clean-up, `runs` must hold the
    /// cleaned masks (as [`CheckedDetectorSettings::fit`] passes them).
    /// With the `shared-estimates` feature.
    ///
    /// # Errors
    /// As [`CheckedDetectorSettings::fit`], and estimates that do not match the runs.
    #[cfg(feature = "shared-estimates")]
    pub fn fit_on_estimates(
        &self,
        info: ModelInfo,
        runs: &[TrainingRun],
        fitted: EstimatorFit,
        estimated: f64,
        progress: &FitProgress<'_>,
    ) -> Result<Detector> {
        self.fit_after_estimator(info, runs, fitted, estimated, progress)
    }

    /// The fit after the estimator's: the residual model, the calibration and the threshold.
    fn fit_after_estimator(
        &self,
        info: ModelInfo,
        runs: &[TrainingRun],
        fitted: EstimatorFit,
        estimated: f64,
        progress: &FitProgress<'_>,
    ) -> Result<Detector> {
        check_data(&info, runs)?;
        let j = info.joints.len();
        let matches = |e: &[Option<Angles>]| {
            e.len() == runs.len()
                && e.iter().zip(runs).all(|(e, r)| {
                    e.as_ref().is_none_or(|e| (e.frames(), e.joints()) == (r.reported.frames(), r.reported.joints()))
                })
        };
        if !matches(&fitted.out_of_sample) || !matches(&fitted.in_sample) {
            return Err(FitDataError::EstimatesDoNotMatchRuns.into());
        }
        let modelled_runs = fitted.out_of_sample_runs(runs);
        if modelled_runs.len() < 3 {
            let (what, got) = ("fit runs with out-of-sample estimates for the residual model", modelled_runs.len());
            return Err(FitDataError::TooFew { what, need: 3, got }.into());
        }

        let residuals: Vec<Mat<f64>> = modelled_runs
            .iter()
            .map(|(run, estimate)| {
                Mat::from_fn(run.frames(), j, |t, c| run.reported.frame(t)[c] - estimate.frame(t)[c])
            })
            .collect();
        let unified = unify_lengths(&residuals, &self.unify).map_err(FitDataError::Lengths)?;
        let estimates: Vec<&Angles> = modelled_runs.iter().map(|&(_, e)| e).collect();
        let cycle = CycleModel::fit(&estimates)?;
        // The phase-indexed model is indexed by the phase tracked from vision
        // (the fit runs streamed back to back, as live); the others by frame.
        let phased = match self.residuals {
            ResidualSettings::Phase { .. } => Some(aligned_by_phase(&estimates, &residuals)?),
            _ => None,
        };
        let cycles = phased.as_ref().map_or(&residuals, |aligned| &aligned.cycles);
        let longest = modelled_runs.iter().map(|(r, _)| r.frames()).max().unwrap_or(0);
        let horizon = longest.max(cycle.nominal_length) + cycle.search;
        let extra_frames = horizon - unified.frames;

        progress(FitStage::ResidualModel, 0, 1);
        let t0 = Instant::now();
        let data = ResidualFit { unified: &unified.replications, cycles, extra_frames };
        let model = Residuals::fit(&self.residuals, data)?;
        progress(FitStage::ResidualModel, 1, 1);
        let modelled = t0.elapsed().as_secs_f64();

        let t0 = Instant::now();
        // Per left-out run, the phase template refitted without it and every
        // run tracked along it back to back.
        let folds = match &phased {
            Some(_) => Some(leave_one_out_phases(&estimates)?),
            None => None,
        };
        let calibration =
            Calibration { unified: &unified.replications, residuals: &residuals, folds: folds.as_deref() };
        let statistics = self.calibration_statistics(&calibration, extra_frames, progress)?;
        let alpha = self.channel_alpha();
        let threshold = match &self.threshold {
            ThresholdSettings::Bootstrap { bootstrap: refits, generator } => {
                // The generator is fitted on the cycles the residual model was fitted on.
                let generator = generator.fit(cycles)?;
                let deployed = model.predictor()?;
                let refit = |simulated: &[Mat<f64>]| -> Result<Box<dyn CycleScorer>> {
                    // The MVGP keeps its kernel (and so its predictive weights);
                    // every other part of every model is refitted as in the fit.
                    if let (Residuals::Mvgp { model, config }, ResidualPredictor::Mvgp(predictor)) = (&model, &deployed)
                    {
                        let refitted = model.with_kernel_held(simulated)?;
                        let predictor = predictor.sharing_weights(&refitted, config)?;
                        let residuals = Residuals::Mvgp { model: refitted, config: *config };
                        return Ok(Box::new(ResidualScorer::with(residuals, ResidualPredictor::Mvgp(predictor))?));
                    }
                    let data = ResidualFit { unified: simulated, cycles: simulated, extra_frames };
                    Ok(Box::new(ResidualScorer::new(Residuals::fit(&self.residuals, data)?)?))
                };
                let draws = |done, total| progress(FitStage::Bootstrap, done, total);
                // The real left-out streams must not alarm on more than α of
                // their frames either: they hold what the generator does not.
                let mut finite: Vec<f64> = statistics.iter().copied().filter(|g| g.is_finite()).collect();
                let floor = crate::quantile::empirical_quantile(&mut finite, alpha);
                let (value, summary) = bootstrap::threshold(
                    &generator,
                    cycles.len(),
                    refits,
                    bootstrap::Target { accumulation: self.accumulation, alpha, floor },
                    &refit,
                    &draws,
                )?;
                Threshold::bootstrapped(alpha, j, &statistics, value, summary)?
            }
            other => Threshold::choose(other.rule(), alpha, j, &statistics)?,
        };
        let image = match (self.residuals.image(), &phased, &folds) {
            (Some(settings), Some(aligned), Some(folds)) => {
                let masks: Vec<&[vistr_data::Mask]> = modelled_runs.iter().map(|(r, _)| r.masks.as_slice()).collect();
                let fold_phases: Vec<&[Vec<usize>]> = folds.iter().map(|f| f.phases.as_slice()).collect();
                let fold_phase_counts: Vec<usize> = folds.iter().map(|f| f.count).collect();
                let data = ImageFitData {
                    masks: &masks,
                    phases: &aligned.phases,
                    fold_phases: &fold_phases,
                    phase_count: aligned.template.phases(),
                    fold_phase_counts: &fold_phase_counts,
                };
                // The image channel keeps the leave-one-run-out quantile (docs/detector.md).
                let rule = match self.threshold.rule() {
                    ThresholdRule::Bootstrap => ThresholdRule::Calibrated,
                    rule => rule,
                };
                Some(settings.fit(&data, rule, alpha)?)
            }
            (Some(_), _, _) => unreachable!("the image channel comes with the phase-indexed model's phases"),
            (None, _, _) => None,
        };
        let calibrated = t0.elapsed().as_secs_f64();

        // The camera's nominal view, from the fit runs' masks, with the foreground count by
        // the phase the stream will report (docs/detector.md, "Camera faults").
        let camera = match &self.camera {
            Some(c) => Some(c.fit(
                runs,
                phased.as_ref().map(|a| (&modelled_runs[..], &a.phases[..], a.template.phases())),
                cycle.nominal_length,
            )?),
            None => None,
        };

        let pixels: Vec<u64> = runs.iter().flat_map(|r| r.masks.iter().map(|m| m.count_ones() as u64)).collect();
        let (fewest, most) = (pixels.iter().copied().min().unwrap_or(0), pixels.iter().copied().max().unwrap_or(0));
        let plausible_pixels = (
            ((fewest as f64 * self.plausible_pixels.0).floor() as u64).max(1),
            (most as f64 * self.plausible_pixels.1).ceil() as u64,
        );

        let (out_rmse, out_mae) = estimate_errors_deg(&modelled_runs);
        let (in_rmse, in_mae) = estimate_errors_deg(&fitted.in_sample_runs(runs));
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
            phase: match phased {
                Some(aligned) => {
                    PhaseSource::Vision { template: aligned.template, nominal_length: cycle.nominal_length }
                }
                None => PhaseSource::FrameCount(cycle),
            },
            image,
            cleanup: self.cleanup,
            plausible_pixels,
            camera,
            summary,
        })
    }

    /// Run `i`'s tested statistics under a residual model fitted without run
    /// `i`, accumulated as `self.accumulation` says over the runs back to back.
    fn calibration_statistics(
        &self,
        data: &Calibration<'_>,
        extra_frames: usize,
        progress: &FitProgress<'_>,
    ) -> Result<Vec<f64>> {
        let n = data.residuals.len();
        let j = data.residuals.first().map_or(0, |r| r.ncols());
        let done = std::sync::atomic::AtomicUsize::new(0);
        // Per left-out run: its standardized innovations and the metric they are tested in.
        let per_run = (0..n)
            .into_par_iter()
            .map(|left_out| {
                let others = |all: &[Mat<f64>]| -> Vec<Mat<f64>> {
                    all.iter().enumerate().filter(|&(k, _)| k != left_out).map(|(_, r)| r.clone()).collect()
                };
                let unified_others = others(data.unified);
                // The phase-indexed model's template is refitted without the
                // left-out run; every run is then tracked along it back to back,
                // as a live stream (the wraps from one cycle into the next are
                // where the phase is hardest to follow).
                let phased = data.folds.map(|folds| {
                    let fold = &folds[left_out];
                    let mut aligned: Vec<Mat<f64>> =
                        data.residuals.iter().zip(&fold.phases).map(|(r, p)| by_phase(r, p, fold.count)).collect();
                    aligned.remove(left_out);
                    (aligned, fold.phases[left_out].clone())
                });
                let cycles_others = match &phased {
                    Some((aligned, _)) => aligned.clone(),
                    None => others(data.residuals),
                };
                let fit = ResidualFit { unified: &unified_others, cycles: &cycles_others, extra_frames };
                let scorer = ResidualScorer::new(Residuals::fit(&self.residuals, fit)?)?;
                let phases = phased.as_ref().map(|(_, phases)| phases.as_slice());
                let innovations = scorer.score(&data.residuals[left_out], phases)?;
                let correlation_inverse = scorer.metric;
                progress(FitStage::Calibration, done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, n);
                Ok((innovations, correlation_inverse))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut accumulator = self.accumulation.start(j);
        let mut parts = vec![0.0; j];
        let mut statistics = Vec::new();
        for (innovations, correlation_inverse) in &per_run {
            for u in innovations.chunks_exact(j) {
                statistics.push(accumulator.update(u, correlation_inverse, &mut parts));
            }
        }
        Ok(statistics)
    }
}

/// The fit data's own checks: at least 3 runs, every mask of the cell's size.
fn check_data(info: &ModelInfo, runs: &[TrainingRun]) -> Result<()> {
    if runs.len() < 3 {
        let what = "nominal fit runs (cross-fitting, then leave-one-run-out calibration)";
        return Err(FitDataError::TooFew { what, need: 3, got: runs.len() }.into());
    }
    let cell = (info.height, info.width);
    for run in runs {
        if let Some((frame, m)) = run.masks.iter().enumerate().find(|(_, m)| (m.height(), m.width()) != cell) {
            let (run, got) = (run.id.clone(), (m.height(), m.width()));
            return Err(FitDataError::MaskSize { run, frame, got, cell }.into());
        }
    }
    let joints = info.joints.len();
    if let Some(run) = runs.iter().find(|r| r.reported.joints() != joints || r.reported.frames() != r.masks.len()) {
        let (run, masks, values) = (run.id.clone(), run.masks.len(), run.reported.as_slice().len());
        return Err(FitDataError::AnglesPerMask { run, masks, values, joints }.into());
    }
    Ok(())
}

/// A fitted residual model scoring a run or a simulated cycle frame by frame.
struct ResidualScorer {
    prototype: ResidualPredictor,
    /// `C⁻¹`, the metric of its standardized innovations.
    metric: Vec<f64>,
}

impl ResidualScorer {
    fn new(model: Residuals) -> Result<Self> {
        let prototype = model.predictor()?;
        Self::with(model, prototype)
    }

    /// With a predictor already built for `model`.
    fn with(model: Residuals, prototype: ResidualPredictor) -> Result<Self> {
        let (metric, _) = model.correlation_inverse()?;
        Ok(Self { prototype, metric })
    }

    /// The standardized innovations of `rows` (`T × J`): the phase-indexed
    /// model at `phases[t]` (at phase `t` without phases), the others by
    /// their one-step predictor through the rows.
    fn score(&self, rows: &Mat<f64>, phases: Option<&[usize]>) -> Result<Vec<f64>> {
        let j = rows.ncols();
        let mut predictor = self.prototype.clone();
        predictor.restart();
        let mut innovations = Vec::with_capacity(rows.nrows() * j);
        let mut row = vec![0.0; j];
        for t in 0..rows.nrows() {
            for (c, x) in row.iter_mut().enumerate() {
                *x = rows[(t, c)];
            }
            let predicted = predictor.predict(phases.map_or(t, |p| p[t]))?;
            predictor.observe(Some(&row))?;
            innovations.extend(standardized(&row, &predicted.mean, &predicted.sd));
        }
        Ok(innovations)
    }
}

impl CycleScorer for ResidualScorer {
    fn innovations(&self, cycle: &Mat<f64>) -> Result<Vec<f64>> {
        self.score(cycle, None)
    }

    fn metric(&self) -> &[f64] {
        &self.metric
    }
}

/// What the leave-one-run-out calibration scores.
struct Calibration<'a> {
    /// The runs' residuals on one grid (MVGP, i.i.d.).
    unified: &'a [Mat<f64>],
    /// The runs' residuals, frame by frame, as scored.
    residuals: &'a [Mat<f64>],
    /// Per left-out run, the phases along a template refitted without it
    /// (phase-indexed model).
    folds: Option<&'a [FoldPhases]>,
}

/// Every run's phases along the phase template fitted without one run.
struct FoldPhases {
    /// Per run, each frame's phase.
    phases: Vec<Vec<usize>>,
    /// The template's number of phases.
    count: usize,
}

/// Per left-out run, the template fitted on the others' estimates and
/// every run tracked along it, back to back.
fn leave_one_out_phases(estimates: &[&Angles]) -> Result<Vec<FoldPhases>> {
    (0..estimates.len())
        .into_par_iter()
        .map(|left_out| {
            let kept: Vec<&Angles> =
                estimates.iter().enumerate().filter(|&(k, _)| k != left_out).map(|(_, e)| *e).collect();
            let template = PhaseTemplate::fit(&kept)?;
            Ok(FoldPhases { phases: track_back_to_back(&template, estimates), count: template.phases() })
        })
        .collect()
}

/// Nominal cycles brought onto the phase tracked from vision.
struct Aligned {
    /// The phase template of the cycles' estimates.
    template: PhaseTemplate,
    /// Each run's frames' phases.
    phases: Vec<Vec<usize>>,
    /// Each run's residuals by phase.
    cycles: Vec<Mat<f64>>,
}

/// The phase template of `estimates` (one nominal cycle per run) and each
/// run's residuals by phase.
fn aligned_by_phase(estimates: &[&Angles], residuals: &[Mat<f64>]) -> Result<Aligned> {
    let template = PhaseTemplate::fit(estimates)?;
    let phases = track_back_to_back(&template, estimates);
    let cycles = residuals.iter().zip(&phases).map(|(r, p)| by_phase(r, p, template.phases())).collect();
    Ok(Aligned { template, phases, cycles })
}

/// Per run, each frame's phase, tracking the runs back to back as one
/// stream (so the wrap from one cycle's end to the next's start is tracked
/// as it is live).
fn track_back_to_back(template: &PhaseTemplate, estimates: &[&Angles]) -> Vec<Vec<usize>> {
    let mut tracker = template.tracker();
    estimates.iter().map(|e| e.rows().map(|x| tracker.observe(template, Some(x)).1).collect()).collect()
}

/// A run's residuals by phase (`phases x J`): each phase the first frame
/// tracked to it (one frame, so that a phase the arm held at keeps a single
/// frame's spread); a phase no frame was tracked to takes the nearest one's.
fn by_phase(residual: &Mat<f64>, phases: &[usize], count: usize) -> Mat<f64> {
    let frames = crate::phase::first_frame_per_phase(phases, count);
    Mat::from_fn(count, residual.ncols(), |p, c| residual[(frames[p], c)])
}
