//! `cargo xtask eval`: the paper's evaluation end to end.
//!
//! Simulates (or opens) a dataset, fits the state estimators (the paper's
//! TR and CNN, and two TR variants: cleaned masks, R bilinear terms) on the
//! `fit` runs, fits every method (an estimator, a residual model, a test) on
//! its estimator's out-of-sample residuals, streams every other run through
//! all detectors at once, and writes `report.json` and `report.md`.

mod figures;
mod report;
mod score;
mod stealth;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow};

use crate::progress::bar;
use vistr_cnn::CnnSettings;
use vistr_data::{CacheLocation, Dataset, MaskCleanup, OpenOptions, Run};
use vistr_detect::{
    Accumulation, Detector, DetectorSettings, EstimatorFit, EstimatorSettings, ImageChannelSettings, ModelInfo,
    ResidualSettings, ThresholdRule, TrainingRun,
};

pub use report::Report;

/// What `cargo xtask eval` was asked for.
pub struct EvalOptions {
    /// A dataset to evaluate; `None` simulates the preset.
    pub data: Option<PathBuf>,
    /// Where the report goes.
    pub out: PathBuf,
    /// The small preset and a shorter CNN training.
    pub quick: bool,
    /// The preset simulated without `--data` (ignored with `--quick`, which is the small one).
    pub preset: vistr_sim::Preset,
    /// The threshold rule of every method.
    pub threshold: ThresholdRule,
    /// The simulation seed.
    pub seed: u64,
}

/// The evaluation's state estimators, fitted once each and shared by their methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EstimatorId {
    /// The paper's tensor regression (1 bilinear term), cross-fitted.
    Tr,
    /// The paper's CNN baseline, on a hold-out split.
    Cnn,
    /// TR on masks cleaned by [`EVAL_CLEANUP`].
    TrClean,
    /// TR with [`EVAL_TERMS`] bilinear terms (vistr's recommended estimator).
    Tr3,
}

impl EstimatorId {
    /// Every estimator, in the order [`fit_estimators`] fits them.
    pub const ALL: [Self; 4] = [Self::Tr, Self::Cnn, Self::TrClean, Self::Tr3];

    /// Its place in the fitted estimators.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Its name in the report.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tr => "tr",
            Self::Cnn => "cnn",
            Self::TrClean => "tr-clean",
            Self::Tr3 => "tr3",
        }
    }
}

/// The residual model of a method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResidualChoice {
    /// The paper's matrix-variate GP.
    Mvgp,
    /// i.i.d. Gaussian residuals (the paper's baseline).
    Iid,
    /// Phase-indexed along the phase tracked from vision.
    Phase,
    /// Phase-indexed, with the image-space channel.
    PhaseImage,
}

impl ResidualChoice {
    /// The detector's settings for it.
    pub fn settings(self) -> ResidualSettings {
        match self {
            Self::Mvgp => ResidualSettings::mvgp(),
            Self::Iid => ResidualSettings::Iid,
            Self::Phase => ResidualSettings::phase(),
            Self::PhaseImage => ResidualSettings::phase_with(Some(ImageChannelSettings::default())),
        }
    }
}

/// One row of the evaluation's method table: an estimator, a residual model, a test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MethodSpec {
    /// `vistr-gp`, `tr-iid`, `cnn-mvgp`, `cnn-iid`, then vistr's extensions.
    pub name: &'static str,
    /// Its estimator.
    pub estimator: EstimatorId,
    /// Its residual model.
    pub residuals: ResidualChoice,
    /// Its test.
    pub accumulation: Accumulation,
    /// Whether `alarms.png` shows it (the paper's four and the main extensions).
    pub in_alarm_figure: bool,
}

/// The evaluated methods: the paper's four, then vistr's extensions (issue 9);
/// `tr3-phase-cusum` is vistr's default detector.
pub const METHODS: [MethodSpec; 16] = {
    use Accumulation::{Cusum, Glr, Mewma, PerFrame};
    use EstimatorId::{Cnn, Tr, Tr3, TrClean};
    use ResidualChoice::{Iid, Mvgp, Phase, PhaseImage};
    const MEWMA: Accumulation = Mewma { lambda: MEWMA_LAMBDA };
    const CUSUM: Accumulation = Cusum { k: CUSUM_K };
    const GLR: Accumulation = Glr { window: GLR_WINDOW };
    const fn row(
        name: &'static str,
        estimator: EstimatorId,
        residuals: ResidualChoice,
        accumulation: Accumulation,
        in_alarm_figure: bool,
    ) -> MethodSpec {
        MethodSpec { name, estimator, residuals, accumulation, in_alarm_figure }
    }
    [
        row("vistr-gp", Tr, Mvgp, PerFrame, true),
        row("tr-iid", Tr, Iid, PerFrame, true),
        row("cnn-mvgp", Cnn, Mvgp, PerFrame, true),
        row("cnn-iid", Cnn, Iid, PerFrame, true),
        row("vistr-gp-mewma", Tr, Mvgp, MEWMA, false),
        row("vistr-gp-cusum", Tr, Mvgp, CUSUM, true),
        row("tr-phase", Tr, Phase, PerFrame, false),
        row("tr-phase-mewma", Tr, Phase, MEWMA, false),
        row("tr-phase-cusum", Tr, Phase, CUSUM, true),
        row("tr-phase-glr", Tr, Phase, GLR, false),
        row("cnn-phase-cusum", Cnn, Phase, CUSUM, true),
        row("tr-clean-phase-cusum", TrClean, Phase, CUSUM, false),
        row("tr3-gp", Tr3, Mvgp, PerFrame, false),
        row("tr3-phase", Tr3, Phase, PerFrame, false),
        row("tr3-phase-cusum", Tr3, Phase, CUSUM, true),
        row("tr3-phase-cusum-image", Tr3, PhaseImage, CUSUM, true),
    ]
};

/// One evaluated method, fitted.
pub struct Method {
    /// Its row of [`METHODS`].
    pub spec: MethodSpec,
    /// The fitted detector.
    pub detector: Detector,
}

impl Method {
    /// Its name.
    pub fn name(&self) -> &'static str {
        self.spec.name
    }

    /// Its estimator's place in the fitted estimators.
    pub fn estimator(&self) -> usize {
        self.spec.estimator.index()
    }
}

/// A state estimator of the evaluation, fitted once and shared by its methods.
pub struct EvalEstimator {
    /// `tr`, `cnn`, or a TR variant.
    pub name: &'static str,
    /// In words, for the report.
    pub what: &'static str,
    /// The fit and its out-of-sample estimates.
    pub fit: EstimatorFit,
    /// The clean-up its masks get (fit and evaluation alike).
    pub cleanup: MaskCleanup,
    /// The fit runs as this estimator saw them (cleaned or not).
    pub runs: Option<Vec<TrainingRun>>,
    /// Seconds its fit took.
    pub seconds: f64,
    /// The paper's RMSE / MAE for it, if the paper has one.
    pub paper: Option<(f64, f64)>,
    /// The method whose phase model measures its gain on the physical deviation.
    pub gain_method: &'static str,
}

impl EvalEstimator {
    /// The fit runs it was fitted on.
    pub fn runs<'a>(&'a self, raw: &'a [TrainingRun]) -> &'a [TrainingRun] {
        self.runs.as_deref().unwrap_or(raw)
    }
}

/// Runs this long (cycles) are the long nominal stream the ARL0 is measured on.
pub const LONG_STREAM_CYCLES: usize = 100;

/// What a run is for in the evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunClass {
    /// Nominal, camera healthy: the holdout false-alarm rate.
    Holdout,
    /// Nominal and at least [`LONG_STREAM_CYCLES`] long: ARL0.
    Long,
    /// Nominal motion with a camera fault.
    Fault,
    /// An attack with a healthy camera.
    Attack,
    /// An attack while the camera is blinded (a fault).
    BlindedAttack,
}

impl RunClass {
    /// The class of `run`.
    pub fn of(run: &Run) -> Self {
        let info = run.info();
        match (info.attack().is_some(), info.fault.is_some()) {
            (true, true) => Self::BlindedAttack,
            (true, false) => Self::Attack,
            (false, true) => Self::Fault,
            (false, false) if info.cycles >= LONG_STREAM_CYCLES => Self::Long,
            (false, false) => Self::Holdout,
        }
    }
}

/// The CNN's settings for the evaluation: its measured defaults for the
/// mask width (docs/cnn.md), with fewer epochs under `--quick`.
pub fn cnn_settings(quick: bool, width: usize) -> CnnSettings {
    let defaults = CnnSettings::for_width(width);
    if quick { CnnSettings { max_epochs: QUICK_EPOCHS, ..defaults } } else { defaults }
}

/// The smoothing of the MEWMA extension (about 20 frames of memory).
const MEWMA_LAMBDA: f64 = 0.1;

/// The reference value of the CUSUM extension (tuned to a shift of one innovation spread).
const CUSUM_K: f64 = 0.5;

/// The window of the GLR extension (4 s: longer than the replays' timing
/// mismatch, shorter than their displacement).
const GLR_WINDOW: usize = 120;

/// The CNN's epoch limit with `--quick`.
const QUICK_EPOCHS: usize = 20;

/// Runs the evaluation.
pub fn run(options: &EvalOptions) -> Result<()> {
    let started = Instant::now();
    let mut timings = Vec::new();
    let data = match &options.data {
        Some(dir) => dir.clone(),
        None => simulated(if options.quick { vistr_sim::Preset::Small } else { options.preset }, options.seed)?,
    };
    timings.push(("data", started.elapsed().as_secs_f64()));
    // No mask cache: every mask is decoded once anyway (the fit runs into
    // memory, the others once for all detectors), and a cache of the
    // hour-long stream alone would take 4 GB.
    let dataset = Dataset::load(&data, &OpenOptions { cache: CacheLocation::Off }).map_err(|errors| {
        let list: Vec<String> = errors.iter().map(|e| format!("  {e}")).collect();
        anyhow!("{} problem(s) in {}:\n{}", errors.len(), data.display(), list.join("\n"))
    })?;
    let t = Instant::now();
    let runs = load_fit_runs(&dataset)?;
    timings.push(("read_fit_masks", t.elapsed().as_secs_f64()));
    let info = dataset.info();
    let j = info.joint_count();
    let model_info = ModelInfo::of_dataset(info);
    println!(
        "evaluating {} ({} fit runs, {} x {} masks, {j} joints, T = {})",
        data.display(),
        runs.len(),
        info.height,
        info.width,
        info.cycle_length
    );

    let estimators = fit_estimators(options, &runs, info.width, j, &mut timings)?;

    let t = Instant::now();
    let mut methods = Vec::new();
    for spec in METHODS {
        let name = spec.name;
        let e = &estimators[spec.estimator.index()];
        let settings = DetectorSettings {
            residuals: spec.residuals.settings(),
            accumulation: spec.accumulation,
            threshold: options.threshold.into(),
            cleanup: e.cleanup,
            ..DetectorSettings::paper()
        };
        let detector = settings
            .check()
            .with_context(|| name)?
            .fit_on_estimates(model_info.clone(), e.runs(&runs), e.fit.clone(), e.seconds, &|_, _, _| {})
            .with_context(|| name)?;
        methods.push(Method { spec, detector });
    }
    timings.push(("residual_models", t.elapsed().as_secs_f64()));

    let t = Instant::now();
    let eval_runs: Vec<&Run> = dataset.runs().iter().filter(|r| !r.info().is_fit()).collect();
    let scores = score::score_runs(&eval_runs, &methods, &estimators)?;
    timings.push(("detection", t.elapsed().as_secs_f64()));
    timings.push(("total", started.elapsed().as_secs_f64()));

    let mut report = Report::new(&dataset, &runs, &estimators, &methods, &eval_runs, &scores, options, timings);
    std::fs::create_dir_all(&options.out).with_context(|| format!("cannot create {}", options.out.display()))?;
    // Every fitted detector, for `vistr detect` and `vistr inspect`.
    let models = options.out.join("models");
    std::fs::create_dir_all(&models).with_context(|| format!("cannot create {}", models.display()))?;
    for m in &methods {
        let path = models.join(format!("{}.vmodel", m.name()));
        m.detector.save(&path).with_context(|| path.display().to_string())?;
    }
    if !options.quick {
        report.add_stealth(&stealth_envelopes(&dataset, options, &methods, &models)?);
    }
    let fitted = [&estimators[EstimatorId::Tr.index()].fit, &estimators[EstimatorId::Cnn.index()].fit];
    let figures = draw_figures(&options.out, &runs, fitted, &methods, &eval_runs, &scores, &info.joints)?;
    report.add_figures(&figures);
    report.write(&options.out)?;
    print!("{}", report.markdown());
    println!("wrote {}", options.out.display());
    Ok(())
}

/// The methods whose stealthy-attack envelope the full evaluation measures:
/// vistr's default and the paper's.
const STEALTH_METHODS: [&str; 2] = ["tr3-phase-cusum", "vistr-gp"];

/// The attacker who knows the detector ([`stealth`]), for
/// [`STEALTH_METHODS`]: each one's silent envelope on the held-out nominal
/// runs, and its crafted worst offset simulated both ways when the dataset
/// was simulated here.
fn stealth_envelopes(
    dataset: &Dataset,
    options: &EvalOptions,
    methods: &[Method],
    models: &Path,
) -> Result<Vec<stealth::StealthReport>> {
    let sim = options.data.is_none().then(|| (vistr_sim::SimConfig::preset(options.preset), options.seed));
    let config = sim.as_ref().map(|(c, _)| c.clone());
    let windows = stealth::Windows::new(dataset, sim)?;
    let kinematics = stealth::gp8(config.as_ref());
    let mut reports = Vec::new();
    for name in STEALTH_METHODS {
        let Some(method) = methods.iter().find(|m| m.name() == name) else { continue };
        println!("the attacker who knows {name}: searching the silent envelope");
        let mut r = stealth::evaluate(&method.detector, name, &windows, Some(&kinematics))?;
        r.check_both_ways(&windows, &method.detector, &models.join(format!("{name}.vmodel")), &options.out)?;
        reports.push(r);
    }
    Ok(reports)
}

/// The clean-up of the `tr-clean` estimator: a causal 3-frame temporal
/// median (tracker noise is independent from frame to frame), then a 3 x 3
/// opening and closing.
pub const EVAL_CLEANUP: MaskCleanup = MaskCleanup { median_frames: 3, open: true, close: true };

/// The bilinear terms of the `tr3` estimator (vistr's recommended TR).
pub const EVAL_TERMS: usize = vistr_detect::RECOMMENDED_TERMS;

/// The evaluation's estimators: TR and the CNN (the paper's), TR on cleaned
/// masks and TR with [`EVAL_TERMS`] bilinear terms.
fn fit_estimators(
    options: &EvalOptions,
    runs: &[TrainingRun],
    width: usize,
    j: usize,
    timings: &mut Vec<(&'static str, f64)>,
) -> Result<Vec<EvalEstimator>> {
    let mut estimators = Vec::new();
    let t = Instant::now();
    let fit = fit_estimator("TR cross-fit", &EstimatorSettings::default(), runs, j)?;
    let seconds = t.elapsed().as_secs_f64();
    timings.push(("tr_cross_fit", seconds));
    let tr = |name, what, fit, runs, cleanup, seconds| EvalEstimator {
        name,
        what,
        fit,
        cleanup,
        runs,
        seconds,
        paper: None,
        gain_method: "",
    };
    estimators.push(EvalEstimator {
        paper: Some((2.79, 2.09)),
        gain_method: "tr-phase",
        ..tr(EstimatorId::Tr.name(), "the paper's tensor regression", fit, None, MaskCleanup::NONE, seconds)
    });

    let t = Instant::now();
    let cnn_settings = EstimatorSettings::Cnn(cnn_settings(options.quick, width));
    let fit = fit_estimator("CNN training (hold-out)", &cnn_settings, runs, j)?;
    let seconds = t.elapsed().as_secs_f64();
    timings.push(("cnn_training", seconds));
    estimators.push(EvalEstimator {
        paper: Some((6.19, 4.99)),
        gain_method: "cnn-phase-cusum",
        ..tr(EstimatorId::Cnn.name(), "the paper's CNN baseline", fit, None, MaskCleanup::NONE, seconds)
    });

    let t = Instant::now();
    let cleaned: Vec<TrainingRun> = runs.iter().map(|r| r.cleaned(&EVAL_CLEANUP)).collect();
    let fit = fit_estimator("TR on cleaned masks", &EstimatorSettings::default(), &cleaned, j)?;
    let seconds = t.elapsed().as_secs_f64();
    timings.push(("tr_clean_cross_fit", seconds));
    estimators.push(EvalEstimator {
        gain_method: "tr-clean-phase-cusum",
        ..tr(
            EstimatorId::TrClean.name(),
            "TR on masks cleaned by a 3-frame median, opening and closing",
            fit,
            Some(cleaned),
            EVAL_CLEANUP,
            seconds,
        )
    });

    let t = Instant::now();
    let fit = fit_estimator("TR with 3 terms", &EstimatorSettings::tensor_regression(EVAL_TERMS), runs, j)?;
    let seconds = t.elapsed().as_secs_f64();
    timings.push(("tr3_cross_fit", seconds));
    estimators.push(EvalEstimator {
        gain_method: "tr3-phase",
        ..tr(EstimatorId::Tr3.name(), "TR with 3 bilinear terms", fit, None, MaskCleanup::NONE, seconds)
    });
    let order: Vec<&str> = estimators.iter().map(|e| e.name).collect();
    assert_eq!(order, EstimatorId::ALL.map(EstimatorId::name), "fitted in EstimatorId's order");
    Ok(estimators)
}

/// Fits an estimator with its own residual source (cross-fit for TR, hold-out for the CNN).
fn fit_estimator(what: &str, settings: &EstimatorSettings, runs: &[TrainingRun], j: usize) -> Result<EstimatorFit> {
    let source = settings.default_source();
    let progress = bar(EstimatorSettings::fits(source, runs.len()) as u64, what);
    let fitted = settings.fit_for_residuals(runs, j, source, &|done, _| progress.set_position(done as u64));
    progress.finish_and_clear();
    fitted.with_context(|| what.to_string())
}

/// The preset simulated once into `target/eval-data/<preset>-seed<seed>`, reused after.
pub(crate) fn simulated(preset: vistr_sim::Preset, seed: u64) -> Result<PathBuf> {
    let name = crate::far::preset_name(preset);
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap_or(Path::new("."));
    let root = workspace.join("target/eval-data").join(format!("{name}-seed{seed}"));
    if root.join("dataset.json").is_file() {
        return Ok(root);
    }
    if root.exists() {
        std::fs::remove_dir_all(&root).with_context(|| format!("cannot clear {}", root.display()))?;
    }
    let progress = bar(0, &format!("simulating the {name} preset"));
    let result = vistr_sim::simulate(vistr_sim::SimConfig::preset(preset), seed, &root, |p| {
        progress.set_length(p.frames_total as u64);
        progress.set_position(p.frames_done as u64);
    });
    progress.finish_and_clear();
    result.with_context(|| format!("simulation into {} failed", root.display()))?;
    Ok(root)
}

fn load_fit_runs(dataset: &Dataset) -> Result<Vec<TrainingRun>> {
    let fit: Vec<&Run> = dataset.fit_runs().collect();
    let progress = bar(fit.iter().map(|r| r.len()).sum::<usize>() as u64, "reading fit masks");
    let runs = fit.iter().map(|run| TrainingRun::from_run(run, || progress.inc(1))).collect::<Result<Vec<_>, _>>();
    progress.finish_and_clear();
    Ok(runs?)
}

/// The constant-profile replay runs, grouped by severity (ascending).
fn replay_groups(runs: &[&Run]) -> Vec<(f64, Vec<usize>)> {
    let mut groups: Vec<(f64, Vec<usize>)> = Vec::new();
    for (k, run) in runs.iter().enumerate() {
        let Some(a) = run.info().attack().filter(|_| RunClass::of(run) == RunClass::Attack) else { continue };
        let constant = a.extra.get("profile").and_then(|v| v.as_str()).is_none_or(|p| p == "constant");
        if a.kind != vistr_data::AttackKind::Replay || !constant {
            continue;
        }
        let Some(severity) = a.severity_cm else { continue };
        match groups.iter_mut().find(|(s, _)| (s - severity).abs() < 1e-9) {
            Some((_, members)) => members.push(k),
            None => groups.push((severity, vec![k])),
        }
    }
    groups.sort_by(|a, b| a.0.total_cmp(&b.0));
    groups
}

fn draw_figures(
    out: &Path,
    runs: &[TrainingRun],
    fitted: [&EstimatorFit; 2],
    methods: &[Method],
    eval_runs: &[&Run],
    scores: &[score::RunScores],
    names: &[String],
) -> Result<Vec<String>> {
    let mut files = vec![figures::angles(out, runs, fitted, names)?];
    let groups = replay_groups(eval_runs);
    // The paper's method, its i.i.d. baseline and the phase-indexed CUSUM, side by side.
    let tr_methods: Vec<(usize, &Method)> = methods
        .iter()
        .enumerate()
        .filter(|(_, m)| ["vistr-gp", "tr-iid", "tr3-phase-cusum"].contains(&m.name()))
        .collect();
    for (severity, members) in &groups {
        let k = members[0];
        let name = format!("residuals-replay-{severity}cm.png");
        files.push(figures::residuals(out, eval_runs[k], &scores[k], &tr_methods, names, &name)?);
    }
    // The alarm figure: the paper's four and the main extensions (all are in report.md).
    let shown: Vec<usize> = (0..methods.len()).filter(|&m| methods[m].spec.in_alarm_figure).collect();
    let method_names: Vec<&str> = shown.iter().map(|&m| methods[m].name()).collect();
    // Per method and severity: the group's summary (alarm frequency on false data, delay from the deviation).
    let summaries: Vec<Vec<vistr_eval::AttackSummary>> = shown
        .iter()
        .map(|&m| {
            groups
                .iter()
                .map(|(severity, ks)| {
                    let tallies: Vec<&vistr_eval::RunTally> = ks.iter().map(|&k| &scores[k].methods[m].tally).collect();
                    vistr_eval::AttackSummary::from_runs("replay", "constant", Some(*severity), &tallies)
                })
                .collect()
        })
        .collect();
    let frequency: Vec<Vec<f64>> =
        summaries.iter().map(|g| g.iter().map(|s| s.deviating_alarm_frequency.unwrap_or(0.0)).collect()).collect();
    let delay: Vec<Vec<f64>> =
        summaries.iter().map(|g| g.iter().map(|s| s.deviation_delay_frames.unwrap_or(0.0)).collect()).collect();
    let false_alarm: Vec<f64> = shown
        .iter()
        .map(|&m| {
            let nominal = eval_runs
                .iter()
                .zip(scores)
                .filter(|(r, _)| RunClass::of(r) == RunClass::Holdout)
                .map(|(_, s)| &s.methods[m].tally);
            vistr_eval::false_alarm_rate(nominal).unwrap_or(0.0)
        })
        .collect();
    let severities: Vec<f64> = groups.iter().map(|g| g.0).collect();
    if !severities.is_empty() {
        files.push(figures::alarms(out, &severities, &frequency, &delay, &false_alarm, &method_names)?);
    }
    Ok(files.iter().filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect())
}
