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
use vistr_data::MaskCleanup;
use vistr_gp::gaussian::PhaseSettings;
use vistr_gp::{MeanUncertainty, MvgpSettings, OneStepConfig, UnifySettings, Window, unify_lengths};

use crate::accumulate::Accumulation;
use crate::bootstrap::{self, BootstrapSettings, CycleScorer};
use crate::camera::CameraSettings;
use crate::cycle::CycleModel;
use crate::detector::{Detector, DetectorParts, ModelInfo, PhaseSource};
use crate::error::{DetectError, Result};
use crate::estimator::{EstimatorFit, EstimatorSettings, ResidualSource, TrainingRun};
use crate::generator::GeneratorSettings;
use crate::image_channel::{ImageChannelSettings, ImageFitData};
use crate::metrics::estimate_errors_deg;
use crate::phase::PhaseTemplate;
use crate::predictor::{ResidualPredictor, standardized};
use crate::residuals::{ResidualFit, ResidualKind, Residuals};
use crate::summary::FitSummary;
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
    /// The phase-indexed model's fit.
    pub phase: PhaseSettings,
    /// The MVGP's conditioning set (default: every earlier frame of the cycle).
    pub window: Window,
    /// Whether `Ω̂` includes the uncertainty of the estimated prior mean.
    pub mean_uncertainty: MeanUncertainty,
    /// The tested statistic: each frame's `g_t` (the paper's), or evidence
    /// accumulated over frames.
    pub accumulation: Accumulation,
    /// The threshold rule.
    pub threshold: ThresholdRule,
    /// The bootstrap behind [`ThresholdRule::Bootstrap`].
    pub bootstrap: BootstrapSettings,
    /// The model of nominal residual cycles the bootstrap draws from.
    pub generator: GeneratorSettings,
    /// The target false-alarm rate per frame (the paper's 0.005).
    pub alpha: f64,
    /// How runs of different lengths are brought onto one grid.
    pub unify: UnifySettings,
    /// Masks with fewer than `min` x the fewest, or more than `max` x the
    /// most foreground pixels seen in the fit runs are implausible.
    pub plausible_pixels: (f64, f64),
    /// What is done to every mask before the estimator sees it.
    pub cleanup: MaskCleanup,
    /// The image-space channel, fused with the joint-space test (each
    /// calibrated at `α/2`); needs [`ResidualKind::Phase`].
    pub image: Option<ImageChannelSettings>,
    /// The camera's health checks and re-registration (`None`: none).
    pub camera: Option<CameraSettings>,
}

/// The bilinear terms of vistr's recommended tensor regression (the paper's model has 1).
pub const RECOMMENDED_TERMS: usize = 3;

impl Default for DetectorSettings {
    /// vistr's recommended detector: the tensor regression with
    /// [`RECOMMENDED_TERMS`] bilinear terms, the phase-indexed residual model
    /// with the phase tracked from vision, and the multivariate CUSUM of its
    /// standardized innovations (`k = 0.5`), calibrated at `α = 0.005`
    /// (docs/detector.md says why).
    fn default() -> Self {
        Self {
            estimator: EstimatorSettings::tensor_regression(RECOMMENDED_TERMS),
            residuals: ResidualKind::Phase,
            accumulation: Accumulation::Cusum { k: 0.5 },
            ..Self::paper()
        }
    }
}

impl DetectorSettings {
    /// The paper's method (ViSTR-GP): the tensor regression, the MVGP's
    /// one-step predictive conditioned on every earlier frame of the cycle,
    /// and each frame's `g_t` tested on its own, with vistr's honest
    /// residuals and leave-one-run-out calibration at `α = 0.005`.
    pub fn paper() -> Self {
        Self {
            estimator: EstimatorSettings::default(),
            residual_source: None,
            residuals: ResidualKind::Mvgp,
            mvgp: MvgpSettings::default(),
            phase: PhaseSettings::default(),
            window: Window::All,
            mean_uncertainty: MeanUncertainty::Include,
            accumulation: Accumulation::PerFrame,
            threshold: ThresholdRule::Bootstrap,
            bootstrap: BootstrapSettings::default(),
            generator: GeneratorSettings::default(),
            alpha: 0.005,
            unify: UnifySettings::default(),
            plausible_pixels: (0.5, 1.5),
            cleanup: MaskCleanup::NONE,
            image: None,
            camera: Some(CameraSettings::default()),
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
    /// Refits of the residual model on simulated cycles for the bootstrap threshold.
    Bootstrap,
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
        self.fit_on_estimates(info, runs, fitted, estimated, progress)
    }

    /// Fits the residual model and the threshold on an estimator already
    /// fitted on `runs` (so several residual models can share one estimator
    /// fit; `self.residual_source` is then unused); `estimated` (seconds) is
    /// recorded in the summary. With a clean-up, `runs` must hold the
    /// cleaned masks (as [`DetectorSettings::fit`] passes them).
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
        // The phase-indexed model is indexed by the phase tracked from vision
        // (the fit runs streamed back to back, as live); the others by frame.
        let phased = match self.residuals {
            ResidualKind::Phase => Some(aligned_by_phase(&estimates, &residuals, j)?),
            _ => None,
        };
        let cycles = phased.as_ref().map_or(&residuals, |aligned| &aligned.cycles);
        let longest = modelled_runs.iter().map(|(r, _)| r.frames()).max().unwrap_or(0);
        let horizon = longest.max(cycle.nominal_length) + cycle.search;
        let config = OneStepConfig {
            window: self.window,
            mean_uncertainty: self.mean_uncertainty,
            extra_frames: horizon - unified.frames,
        };

        progress(FitStage::ResidualModel, 0, 1);
        let t0 = Instant::now();
        let data = ResidualFit { unified: &unified.replications, cycles, mvgp: &self.mvgp, phase: &self.phase, config };
        let model = Residuals::fit(self.residuals, data)?;
        progress(FitStage::ResidualModel, 1, 1);
        let modelled = t0.elapsed().as_secs_f64();

        let t0 = Instant::now();
        // Per left-out run, the phase template refitted without it and every
        // run tracked along it back to back.
        let folds = match &phased {
            Some(_) => Some(leave_one_out_phases(&estimates, j)?),
            None => None,
        };
        let calibration =
            Calibration { unified: &unified.replications, residuals: &residuals, folds: folds.as_deref() };
        let statistics = self.calibration_statistics(&calibration, config, progress)?;
        // Two channels share the false-alarm budget.
        let alpha = if self.image.is_some() { self.alpha / 2.0 } else { self.alpha };
        let threshold = match self.threshold {
            ThresholdRule::Bootstrap => {
                // The generator is fitted on the cycles the residual model was fitted on.
                let generator = self.generator.fit(cycles)?;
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
                    let data = ResidualFit {
                        unified: simulated,
                        cycles: simulated,
                        mvgp: &self.mvgp,
                        phase: &self.phase,
                        config,
                    };
                    Ok(Box::new(ResidualScorer::new(Residuals::fit(self.residuals, data)?)?))
                };
                let draws = |done, total| progress(FitStage::Bootstrap, done, total);
                // The real left-out streams must not alarm on more than α of
                // their frames either: they hold what the generator does not.
                let mut finite: Vec<f64> = statistics.iter().copied().filter(|g| g.is_finite()).collect();
                let floor = crate::quantile::empirical_quantile(&mut finite, alpha);
                let (value, summary) = bootstrap::threshold(
                    &generator,
                    cycles.len(),
                    &self.bootstrap,
                    bootstrap::Target { accumulation: self.accumulation, alpha, floor },
                    &refit,
                    &draws,
                )?;
                Threshold::bootstrapped(alpha, j, &statistics, value, summary)?
            }
            rule => Threshold::choose(rule, alpha, j, &statistics)?,
        };
        let image = match (&self.image, &phased, &folds) {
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
                let rule =
                    if self.threshold == ThresholdRule::Bootstrap { ThresholdRule::Calibrated } else { self.threshold };
                Some(settings.fit(&data, rule, alpha)?)
            }
            (Some(_), _, _) => unreachable!("DetectorSettings::check refuses an image channel without phase residuals"),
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
                reason: "MEWMA lambda must lie in (0, 1], CUSUM k must be finite and >= 0, the GLR window >= 1",
            });
        }
        if self.image.is_some() && self.residuals != ResidualKind::Phase {
            // Refused before any data is read (the fit would refuse it only at the end).
            return Err(DetectError::InvalidSetting {
                name: "image",
                value: self.residuals.name().to_string(),
                reason: "the image channel is indexed by the phase tracked from vision: it needs the phase-indexed residual model",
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

    /// Run `i`'s tested statistics under a residual model fitted without run
    /// `i`, accumulated as `self.accumulation` says over the runs back to back.
    fn calibration_statistics(
        &self,
        data: &Calibration<'_>,
        config: OneStepConfig,
        progress: &(dyn Fn(FitStage, usize, usize) + Sync),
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
                let fit = ResidualFit {
                    unified: &unified_others,
                    cycles: &cycles_others,
                    mvgp: &self.mvgp,
                    phase: &self.phase,
                    config,
                };
                let scorer = ResidualScorer::new(Residuals::fit(self.residuals, fit)?)?;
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
fn leave_one_out_phases(estimates: &[&[f64]], joints: usize) -> Result<Vec<FoldPhases>> {
    (0..estimates.len())
        .into_par_iter()
        .map(|left_out| {
            let kept: Vec<&[f64]> =
                estimates.iter().enumerate().filter(|&(k, _)| k != left_out).map(|(_, e)| *e).collect();
            let template = PhaseTemplate::fit(&kept, joints)?;
            Ok(FoldPhases { phases: track_back_to_back(&template, estimates, joints), count: template.phases() })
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
fn aligned_by_phase(estimates: &[&[f64]], residuals: &[Mat<f64>], joints: usize) -> Result<Aligned> {
    let template = PhaseTemplate::fit(estimates, joints)?;
    let phases = track_back_to_back(&template, estimates, joints);
    let cycles = residuals.iter().zip(&phases).map(|(r, p)| by_phase(r, p, template.phases())).collect();
    Ok(Aligned { template, phases, cycles })
}

/// Per run, each frame's phase, tracking the runs back to back as one
/// stream (so the wrap from one cycle's end to the next's start is tracked
/// as it is live).
fn track_back_to_back(template: &PhaseTemplate, estimates: &[&[f64]], joints: usize) -> Vec<Vec<usize>> {
    let mut tracker = template.tracker();
    estimates.iter().map(|e| e.chunks_exact(joints).map(|x| tracker.observe(template, Some(x)).1).collect()).collect()
}

/// A run's residuals by phase (`phases x J`): each phase the first frame
/// tracked to it (one frame, so that a phase the arm held at keeps a single
/// frame's spread); a phase no frame was tracked to takes the nearest one's.
fn by_phase(residual: &Mat<f64>, phases: &[usize], count: usize) -> Mat<f64> {
    let frames = crate::phase::first_frame_per_phase(phases, count);
    Mat::from_fn(count, residual.ncols(), |p, c| residual[(frames[p], c)])
}
