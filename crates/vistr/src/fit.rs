//! `vistr fit`: fit a detector on a dataset's nominal fit runs and save it.

use std::path::Path;
use std::sync::Mutex;

use anyhow::{Result, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use vistr_cnn::CnnSettings;
use vistr_data::{CacheLocation, Dataset, OpenOptions, Run};
use vistr_detect::{DetectorSettings, EstimatorSettings, FitStage, ModelInfo, TrainingRun};

/// The state estimator `vistr fit --estimator` asks for.
#[derive(Clone, Copy, Debug)]
pub enum EstimatorChoice {
    /// The tensor regression with this many bilinear terms and its other defaults.
    TensorRegression {
        /// `R` (1: the paper's model).
        terms: usize,
    },
    /// The CNN with its measured defaults, which follow the mask width.
    Cnn,
}

impl EstimatorChoice {
    fn settings(self, width: usize) -> EstimatorSettings {
        match self {
            Self::TensorRegression { terms } => EstimatorSettings::tensor_regression(terms),
            Self::Cnn => EstimatorSettings::Cnn(CnnSettings::for_width(width)),
        }
    }
}

/// Opens a dataset; the error lists every problem the reader found.
pub fn open_dataset(data: &Path, cache: CacheLocation) -> Result<Dataset> {
    Dataset::load(data, &OpenOptions { cache }).map_err(|errors| {
        let list: Vec<String> = errors.iter().map(|e| format!("  {e}")).collect();
        anyhow!("{} problem(s) in the dataset {}:\n{}", errors.len(), data.display(), list.join("\n"))
    })
}

/// A bar on standard error (hidden when it is not a terminal).
pub fn bar(length: u64, what: &str) -> ProgressBar {
    let template = format!("{what:<28} {{bar:40}} {{pos}}/{{len}} ({{elapsed}}, {{eta}} left)");
    ProgressBar::new(length).with_style(ProgressStyle::with_template(&template).expect("a valid progress template"))
}

/// Runs the command; `settings.estimator` is replaced by `estimator`'s.
pub fn run(
    data: &Path,
    out: &Path,
    estimator: EstimatorChoice,
    settings: &DetectorSettings,
    cache: CacheLocation,
) -> Result<()> {
    // Bad settings are refused before the dataset is read.
    settings.check()?;
    let dataset = open_dataset(data, cache)?;
    let info = dataset.info();
    let settings = DetectorSettings { estimator: estimator.settings(info.width), ..settings.clone() }.check()?;
    let fit_runs: Vec<&Run> = dataset.fit_runs().collect();
    if fit_runs.is_empty() {
        bail!("{}: no nominal run has split \"fit\"", data.join("dataset.json").display());
    }
    let frames: usize = fit_runs.iter().map(|r| r.len()).sum();
    let reading = bar(frames as u64, "reading fit masks");
    let runs =
        fit_runs.iter().map(|run| TrainingRun::from_run(run, || reading.inc(1))).collect::<Result<Vec<_>, _>>()?;
    reading.finish_and_clear();
    println!(
        "fitting on {} nominal runs ({frames} frames of {} x {}, {} joints), residuals {}, threshold {} at alpha = {}{}, mask clean-up: {}",
        runs.len(),
        info.height,
        info.width,
        info.joint_count(),
        settings.residuals.name(),
        settings.threshold.rule().name(),
        settings.alpha,
        if settings.residuals.image().is_some() {
            " (alpha/2 each for the joint-space test and the image channel)"
        } else {
            ""
        },
        settings.cleanup.describe()
    );
    let model_info = ModelInfo::of_dataset(info);
    let bars: Mutex<Option<(FitStage, ProgressBar)>> = Mutex::new(None);
    let progress = |stage: FitStage, done: usize, total: usize| {
        let Ok(mut current) = bars.lock() else { return };
        if current.as_ref().is_none_or(|(s, _)| *s != stage) {
            if let Some((_, old)) = current.take() {
                old.finish_and_clear();
            }
            let what = match stage {
                FitStage::Estimator => "estimator fits",
                FitStage::ResidualModel => "residual model",
                FitStage::Calibration => "calibration (leave-run-out)",
                FitStage::Bootstrap => "threshold (bootstrap)",
            };
            *current = Some((stage, bar(total as u64, what)));
        }
        if let Some((_, b)) = current.as_ref() {
            b.set_position(done as u64);
        }
    };
    let detector = settings.fit(model_info, &runs, &progress)?;
    if let Ok(mut current) = bars.lock()
        && let Some((_, b)) = current.take()
    {
        b.finish_and_clear();
    }
    print!("{}", crate::inspect::describe(&detector));
    detector.save(out)?;
    println!("saved {}", out.display());
    Ok(())
}
