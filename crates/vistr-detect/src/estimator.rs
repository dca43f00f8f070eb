//! The vision state estimator: mask in, joint angles out, behind one trait,
//! and how it is fitted so that its residuals are honest (cross-fitting or a
//! hold-out split).
//!
//! The detector only needs [`StateEstimator`]; [`Estimator`] is the closed set
//! of estimators a model file can hold (the tensor regression, and the CNN
//! baseline with feature `cnn`), [`EstimatorSettings`] says how to fit one,
//! and [`ResidualSource`] how to obtain the estimates its residual model is
//! fitted on.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vistr_data::{Angles, Mask, MaskCleanup};
use vistr_tr::{AlsSettings, GramAccumulator, MaskBasis, TensorRegression, TrSettings, project_all};

use crate::error::{DetectError, FitDataError, Result, SettingsError};

/// Anything that turns a mask into joint angles (radians).
pub trait StateEstimator: Send + Sync {
    /// The number of joints `J` it estimates.
    fn joints(&self) -> usize;

    /// The mask size `(height, width)` it takes.
    fn mask_size(&self) -> (usize, usize);

    /// Writes the estimate for `mask` into `out` (length `J`).
    ///
    /// # Errors
    /// A mask of the wrong size or an `out` of the wrong length.
    fn estimate_into(&self, mask: &Mask, out: &mut [f64]) -> Result<()>;
}

/// The estimators a detector can be built on.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Estimator {
    /// The paper's bilinear tensor regression (`vistr-tr`).
    TensorRegression(TensorRegression),
    /// The paper's CNN baseline (`vistr-cnn`, feature `cnn`).
    #[cfg(feature = "cnn")]
    Cnn(vistr_cnn::CnnModel),
}

impl Estimator {
    /// Short name, as `vistr fit --estimator` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::TensorRegression(_) => "tr",
            #[cfg(feature = "cnn")]
            Self::Cnn(_) => "cnn",
        }
    }

    /// One line on what was fitted.
    pub fn describe(&self) -> String {
        match self {
            Self::TensorRegression(m) => {
                let r = m.report();
                format!(
                    "tensor regression: P = {} (keeps {:.1}% of the mode-h energy), Q = {} ({:.1}%), intercept {:?}, \
                     ALS {} sweeps{}, {} training frames",
                    r.rank_h,
                    100.0 * r.kept_share_h,
                    r.rank_w,
                    100.0 * r.kept_share_w,
                    m.intercept_kind(),
                    r.iterations,
                    if r.converged { " (converged)" } else { " (NOT converged)" },
                    r.frames
                )
            }
            #[cfg(feature = "cnn")]
            Self::Cnn(m) => {
                let (h, w) = m.mask_size();
                let history = m.history();
                let best = history.iter().find(|e| e.epoch == m.best_epoch());
                format!(
                    "CNN: {h} x {w} masks downsampled by {} ({} x {} input), weights of epoch {} of {}{}",
                    m.downsample(),
                    h.div_ceil(m.downsample()),
                    w.div_ceil(m.downsample()),
                    m.best_epoch(),
                    history.len(),
                    best.map_or(String::new(), |e| format!(
                        ", validation loss {:.4} (standardised)",
                        e.validation_loss
                    ))
                )
            }
        }
    }
}

impl StateEstimator for Estimator {
    fn joints(&self) -> usize {
        match self {
            Self::TensorRegression(m) => m.joints(),
            #[cfg(feature = "cnn")]
            Self::Cnn(m) => m.joints(),
        }
    }

    fn mask_size(&self) -> (usize, usize) {
        match self {
            Self::TensorRegression(m) => (m.height(), m.width()),
            #[cfg(feature = "cnn")]
            Self::Cnn(m) => m.mask_size(),
        }
    }

    fn estimate_into(&self, mask: &Mask, out: &mut [f64]) -> Result<()> {
        match self {
            Self::TensorRegression(m) => Ok(m.predict_into(mask, out)?),
            #[cfg(feature = "cnn")]
            Self::Cnn(m) => {
                let estimate = m.predict(mask)?;
                if estimate.len() != out.len() {
                    return Err(DetectError::EstimateLength { got: estimate.len(), joints: out.len() });
                }
                out.copy_from_slice(&estimate);
                Ok(())
            }
        }
    }
}

/// One nominal training run: its masks and reported angles.
#[derive(Clone, Debug)]
pub struct TrainingRun {
    /// The run's id (for messages).
    pub id: String,
    /// One mask per frame.
    pub masks: Vec<Mask>,
    /// Reported angles (radians), one frame a mask.
    pub reported: Angles,
}

impl TrainingRun {
    /// Reads a dataset run's masks and reported angles, calling `on_frame`
    /// after each decoded mask (for progress bars).
    ///
    /// # Errors
    /// The first mask that cannot be read.
    pub fn from_run(run: &vistr_data::Run, mut on_frame: impl FnMut()) -> vistr_data::Result<Self> {
        let mut masks = Vec::with_capacity(run.len());
        for mask in run.masks() {
            masks.push(mask?);
            on_frame();
        }
        Ok(Self { id: run.id().to_string(), masks, reported: run.reported().clone() })
    }

    /// The number of frames.
    pub fn frames(&self) -> usize {
        self.masks.len()
    }

    /// The run with its masks cleaned as a stream would clean them
    /// ([`MaskCleanup::clean_run`]).
    pub fn cleaned(&self, cleanup: &MaskCleanup) -> Self {
        Self { masks: cleanup.clean_run(&self.masks), ..self.clone() }
    }
}

/// Where the residual model's estimates come from. The residual model must
/// describe the errors of the estimator the detector deploys, on runs that
/// estimator has not seen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ResidualSource {
    /// Cross-fitting: run `i` is in fold `i mod folds` (`None`: one fold per
    /// run) and its estimates come from a model fitted on the other folds;
    /// the deployed estimator is refitted on all runs. Right for an estimator
    /// whose refits agree to well within its error, as the tensor regression's
    /// (a convex fit on almost the same data).
    CrossFit {
        /// The number of folds; `None` leaves each run out in turn.
        folds: Option<usize>,
    },
    /// A hold-out split: the deployed estimator is fitted on the other runs
    /// and estimates the `runs` held-out ones (spread evenly over the fit
    /// runs; `None`: half of them), on which the residual model is fitted.
    /// Right for an estimator whose refits differ by more than its error,
    /// as the CNN's (a non-convex fit from a random start).
    HoldOut {
        /// How many runs to hold out (at least 3); `None`: half, rounded down.
        runs: Option<usize>,
    },
}

impl ResidualSource {
    /// In words, for summaries and reports.
    pub fn describe(&self, runs: usize) -> String {
        match *self {
            Self::CrossFit { folds: None } => "leave-one-run-out cross-fit".into(),
            Self::CrossFit { folds: Some(k) } if k == runs => "leave-one-run-out cross-fit".into(),
            Self::CrossFit { folds: Some(k) } => format!("{k}-fold cross-fit by run"),
            Self::HoldOut { runs: held } => {
                let held = held.unwrap_or(runs / 2);
                format!("hold-out: estimator fitted on {} runs, residuals from the other {held}", runs - held)
            }
        }
    }

    /// The held-out run indices of a [`ResidualSource::HoldOut`] split of
    /// `runs` runs: `held` of them, evenly spread.
    fn held_out(held: usize, runs: usize) -> Vec<usize> {
        (0..held).map(|i| (2 * i + 1) * runs / (2 * held)).collect()
    }
}

/// A deployed estimator and the estimates the residual model is fitted on.
#[derive(Clone, Debug)]
pub struct EstimatorFit {
    /// The estimator the detector uses.
    pub estimator: Estimator,
    /// How the estimates were obtained.
    pub source: ResidualSource,
    /// Per run, its estimates (radians) by a model fitted without the run,
    /// `None` for the runs the deployed estimator was trained on under
    /// [`ResidualSource::HoldOut`]. The residual model is fitted on the runs
    /// that have them.
    pub out_of_sample: Vec<Option<Angles>>,
    /// Per run: estimates by the deployed estimator on the runs it was
    /// trained on (in sample), `None` for the others.
    pub in_sample: Vec<Option<Angles>>,
}

impl EstimatorFit {
    /// The runs with out-of-sample estimates, paired with them.
    pub fn out_of_sample_runs<'a>(&'a self, runs: &'a [TrainingRun]) -> Vec<(&'a TrainingRun, &'a Angles)> {
        pair(runs, &self.out_of_sample)
    }

    /// The runs with in-sample estimates, paired with them.
    pub fn in_sample_runs<'a>(&'a self, runs: &'a [TrainingRun]) -> Vec<(&'a TrainingRun, &'a Angles)> {
        pair(runs, &self.in_sample)
    }
}

fn pair<'a>(runs: &'a [TrainingRun], estimates: &'a [Option<Angles>]) -> Vec<(&'a TrainingRun, &'a Angles)> {
    runs.iter().zip(estimates).filter_map(|(r, e)| e.as_ref().map(|e| (r, e))).collect()
}

/// The coefficient ridge `ρ` of a tensor regression with several terms
/// (`vistr_tr::AlsSettings::coefficient_ridge`): the smallest of those
/// measured that keeps its cross-fitted residual model within the
/// false-alarm budget on seeds 0-4 of the paper preset (1e-4 was unstable,
/// 3e-3 cost accuracy; docs/detector.md).
pub const MULTI_TERM_RIDGE: f64 = 1e-3;

/// How to fit a state estimator.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum EstimatorSettings {
    /// The tensor regression with these settings.
    TensorRegression(TrSettings),
    /// The CNN baseline with these settings.
    #[cfg(feature = "cnn")]
    Cnn(vistr_cnn::CnnSettings),
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self::TensorRegression(TrSettings::default())
    }
}

impl EstimatorSettings {
    /// The tensor regression with `terms` bilinear terms (1: the paper's
    /// model) and its other defaults.
    pub fn tensor_regression(terms: usize) -> Self {
        let defaults = TrSettings::default();
        // Several terms need the coefficient ridge to be stable under refits
        // (docs/detector.md, "Cross-fitting the 3-term tensor regression").
        let coefficient_ridge = if terms > 1 { MULTI_TERM_RIDGE } else { 0.0 };
        Self::TensorRegression(TrSettings { terms, als: AlsSettings { coefficient_ridge, ..defaults.als }, ..defaults })
    }

    /// The residual source that suits this estimator (see [`ResidualSource`]):
    /// leave-one-run-out cross-fitting for the tensor regression, a hold-out
    /// half for the CNN, whose refits from a random start differ by more
    /// than its error. A tensor regression with several terms cross-fits
    /// only with its coefficient ridge ([`EstimatorSettings::tensor_regression`]
    /// sets it): without it its refits land in different local minima
    /// (docs/detector.md).
    pub fn default_source(&self) -> ResidualSource {
        match self {
            Self::TensorRegression(_) => ResidualSource::CrossFit { folds: None },
            #[cfg(feature = "cnn")]
            Self::Cnn(_) => ResidualSource::HoldOut { runs: None },
        }
    }

    /// The number of estimator fits `source` takes on `runs` runs (for progress bars).
    pub fn fits(source: ResidualSource, runs: usize) -> usize {
        match source {
            ResidualSource::CrossFit { folds } => folds.unwrap_or(runs) + 1,
            ResidualSource::HoldOut { .. } => 1,
        }
    }

    /// Fits the deployed estimator on `runs` and the estimates for the
    /// residual model as `source` says. `progress(done, total)` is called
    /// after each estimator fit.
    ///
    /// # Errors
    /// Fewer than 2 runs, a bad fold or hold-out count, runs whose masks or
    /// angles disagree, or a failing fit (the message names the fold).
    pub fn fit_for_residuals(
        &self,
        runs: &[TrainingRun],
        joints: usize,
        source: ResidualSource,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<EstimatorFit> {
        check_runs(runs, joints)?;
        match source {
            ResidualSource::CrossFit { folds } => {
                let folds = folds.unwrap_or(runs.len());
                if !(2..=runs.len()).contains(&folds) {
                    let reason = "cross-fitting needs between 2 and the number of fit runs folds";
                    return Err(SettingsError::out_of_range("residual_source.folds", folds as f64, reason).into());
                }
                let CrossFitted { estimator, out_of_fold, in_sample } =
                    self.cross_fit(runs, joints, folds, progress)?;
                Ok(EstimatorFit {
                    estimator,
                    source,
                    out_of_sample: out_of_fold.into_iter().map(Some).collect(),
                    in_sample: in_sample.into_iter().map(Some).collect(),
                })
            }
            ResidualSource::HoldOut { runs: held } => {
                let held = held.unwrap_or(runs.len() / 2);
                if !(3..runs.len()).contains(&held) {
                    let reason = "needs at least 3 held-out runs (leave-one-run-out calibration) and 1 to train on";
                    return Err(SettingsError::out_of_range("residual_source.runs", held as f64, reason).into());
                }
                let test = ResidualSource::held_out(held, runs.len());
                let train: Vec<usize> = (0..runs.len()).filter(|k| !test.contains(k)).collect();
                let estimator = self.fit_on(runs, &train, joints)?;
                progress(1, 1);
                let mut out_of_sample = vec![None; runs.len()];
                let mut in_sample = vec![None; runs.len()];
                for (k, run) in runs.iter().enumerate() {
                    let estimates = Some(estimate_run(&estimator, run)?);
                    if test.contains(&k) {
                        out_of_sample[k] = estimates;
                    } else {
                        in_sample[k] = estimates;
                    }
                }
                Ok(EstimatorFit { estimator, source, out_of_sample, in_sample })
            }
        }
    }

    /// Fits on the runs `train`.
    fn fit_on(&self, runs: &[TrainingRun], train: &[usize], joints: usize) -> Result<Estimator> {
        match self {
            Self::TensorRegression(settings) => {
                let masks: Vec<Mask> = train.iter().flat_map(|&k| runs[k].masks.iter().cloned()).collect();
                let angles = Angles::from_frames(joints, train.iter().flat_map(|&k| runs[k].reported.rows()));
                Ok(Estimator::TensorRegression(settings.check()?.fit(&masks, &angles)?))
            }
            #[cfg(feature = "cnn")]
            Self::Cnn(settings) => fit_cnn(settings, runs, train, joints).map(Estimator::Cnn),
        }
    }

    /// Cross-fits in `folds` folds.
    fn cross_fit(
        &self,
        runs: &[TrainingRun],
        joints: usize,
        folds: usize,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<CrossFitted> {
        match self {
            Self::TensorRegression(settings) => cross_fit_tr(settings, runs, joints, folds, progress),
            #[cfg(feature = "cnn")]
            Self::Cnn(settings) => cross_fit_cnn(settings, runs, joints, folds, progress),
        }
    }

    /// Short name, as `vistr fit --estimator` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::TensorRegression(_) => "tr",
            #[cfg(feature = "cnn")]
            Self::Cnn(_) => "cnn",
        }
    }
}

/// A cross-fit: the estimator refitted on all runs, and per run the
/// estimates of the fold model that left it out and of the refit.
struct CrossFitted {
    estimator: Estimator,
    out_of_fold: Vec<Angles>,
    in_sample: Vec<Angles>,
}

fn check_runs(runs: &[TrainingRun], joints: usize) -> Result<()> {
    if runs.len() < 2 {
        return Err(
            FitDataError::TooFew { what: "nominal fit runs for cross-fitting", need: 2, got: runs.len() }.into()
        );
    }
    for run in runs {
        if run.masks.is_empty() {
            return Err(FitDataError::EmptyRun { run: run.id.clone() }.into());
        }
        if run.reported.joints() != joints || run.reported.frames() != run.masks.len() {
            let (run, masks, values) = (run.id.clone(), run.masks.len(), run.reported.as_slice().len());
            return Err(FitDataError::AnglesPerMask { run, masks, values, joints }.into());
        }
    }
    Ok(())
}

/// The Gram matrices are sums over frames, so each fold merges the per-run
/// sums instead of re-reading the masks: a fold costs one eigendecomposition,
/// one projection pass and ALS.
fn cross_fit_tr(
    settings: &TrSettings,
    runs: &[TrainingRun],
    joints: usize,
    folds: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CrossFitted> {
    let checked = settings.check()?;
    let (height, width) = (runs[0].masks[0].height(), runs[0].masks[0].width());
    let grams: Vec<GramAccumulator> = runs
        .iter()
        .map(|r| GramAccumulator::from_masks(height, width, &r.masks))
        .collect::<std::result::Result<_, _>>()?;
    let total = folds + 1;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let fit_on = |train: &[usize]| -> Result<TensorRegression> {
        let mut gram = grams[train[0]].clone();
        for &k in &train[1..] {
            gram.merge(&grams[k]);
        }
        let basis = MaskBasis::from_grams(&gram.finish(), settings.rank_h, settings.rank_w)?;
        let mut frames = Vec::new();
        let mut angles = Angles::from_rows(joints, Vec::new());
        for &k in train {
            frames.extend(project_all(&basis, &runs[k].masks)?);
            angles.append(&runs[k].reported);
        }
        let model = checked.fit_projected(basis, frames, &angles)?;
        progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total);
        Ok(model)
    };
    let out_of_fold = out_of_fold(runs, folds, |train, test| {
        let model = fit_on(train)?;
        test.iter().map(|&k| Ok(model.predict_batch(&runs[k].masks)?)).collect()
    })?;
    let all: Vec<usize> = (0..runs.len()).collect();
    let model = fit_on(&all)?;
    let in_sample = runs.iter().map(|r| model.predict_batch(&r.masks)).collect::<std::result::Result<_, _>>()?;
    Ok(CrossFitted { estimator: Estimator::TensorRegression(model), out_of_fold, in_sample })
}

/// Each run's estimates from the model of the fold that holds it out.
/// `fit_and_predict(train, test)` fits on `train` and returns the estimates
/// of each run in `test`; folds run in parallel.
fn out_of_fold(
    runs: &[TrainingRun],
    folds: usize,
    fit_and_predict: impl Fn(&[usize], &[usize]) -> Result<Vec<Angles>> + Sync,
) -> Result<Vec<Angles>> {
    let per_fold = (0..folds)
        .into_par_iter()
        .map(|fold| {
            let (test, train): (Vec<usize>, Vec<usize>) = (0..runs.len()).partition(|k| k % folds == fold);
            let estimates = fit_and_predict(&train, &test).map_err(|e| DetectError::Fold {
                without: test.iter().map(|&k| runs[k].id.clone()).collect(),
                source: Box::new(e),
            })?;
            Ok(test.into_iter().zip(estimates).collect::<Vec<_>>())
        })
        .collect::<Result<Vec<_>>>()?;
    let mut estimates: Vec<Option<Angles>> = vec![None; runs.len()];
    for (k, e) in per_fold.into_iter().flatten() {
        estimates[k] = Some(e);
    }
    Ok(estimates.into_iter().map(|e| e.expect("every run is in one fold")).collect())
}

/// The estimates of `estimator` for every frame of `run`.
fn estimate_run(estimator: &Estimator, run: &TrainingRun) -> Result<Angles> {
    match estimator {
        Estimator::TensorRegression(model) => Ok(model.predict_batch(&run.masks)?),
        #[cfg(feature = "cnn")]
        Estimator::Cnn(model) => Ok(model.predict_batch(&run.masks)?),
    }
}

/// The CNN trained on the runs `train`.
#[cfg(feature = "cnn")]
fn fit_cnn(
    settings: &vistr_cnn::CnnSettings,
    runs: &[TrainingRun],
    train: &[usize],
    joints: usize,
) -> Result<vistr_cnn::CnnModel> {
    let masks = train.iter().flat_map(|&k| runs[k].masks.iter().cloned());
    let angles = Angles::from_frames(joints, train.iter().flat_map(|&k| runs[k].reported.rows()));
    Ok(settings.check()?.fit(masks, &angles, |_| {})?)
}

#[cfg(feature = "cnn")]
fn cross_fit_cnn(
    settings: &vistr_cnn::CnnSettings,
    runs: &[TrainingRun],
    joints: usize,
    folds: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CrossFitted> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let fit_on = |train: &[usize]| -> Result<Estimator> {
        let model = fit_cnn(settings, runs, train, joints)?;
        progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, folds + 1);
        Ok(Estimator::Cnn(model))
    };
    let out_of_fold = out_of_fold(runs, folds, |train, test| {
        let model = fit_on(train)?;
        test.iter().map(|&k| estimate_run(&model, &runs[k])).collect()
    })?;
    let all: Vec<usize> = (0..runs.len()).collect();
    let model = fit_on(&all)?;
    let in_sample = runs.iter().map(|run| estimate_run(&model, run)).collect::<Result<_>>()?;
    Ok(CrossFitted { estimator: model, out_of_fold, in_sample })
}
