//! `cargo xtask eval`: the paper's evaluation end to end.
//!
//! Simulates (or opens) a dataset, cross-fits the two state estimators (TR
//! and CNN) on the `fit` runs, fits the four methods (each estimator with the
//! MVGP and with i.i.d. residuals) on the same cross-fitted residuals, streams
//! every other run through all four detectors at once, and writes
//! `report.json` and `report.md`.

mod figures;
mod report;
mod score;

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use vistr_cnn::CnnSettings;
use vistr_data::{CacheLocation, Dataset, OpenOptions, Run};
use vistr_detect::{
    Accumulation, Detector, DetectorSettings, EstimatorFit, EstimatorSettings, ModelInfo, ResidualKind, ThresholdRule,
    TrainingRun,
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
    /// The threshold rule of every method.
    pub threshold: ThresholdRule,
    /// The simulation seed.
    pub seed: u64,
}

/// One of the four methods.
pub struct Method {
    /// `vistr-gp`, `tr-iid`, `cnn-mvgp`, `cnn-iid`.
    pub name: &'static str,
    /// 0 for TR, 1 for the CNN.
    pub estimator: usize,
    /// The fitted detector.
    pub detector: Detector,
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

/// A bar on standard error (hidden when it is not a terminal).
fn bar(length: u64, what: &str) -> ProgressBar {
    let template = format!("{what:<26} {{bar:40}} {{pos}}/{{len}} ({{elapsed}}, {{eta}} left)");
    ProgressBar::new(length).with_style(ProgressStyle::with_template(&template).expect("a valid progress template"))
}

/// Runs the evaluation.
pub fn run(options: &EvalOptions) -> Result<(), String> {
    let started = Instant::now();
    let mut timings = Vec::new();
    let data = match &options.data {
        Some(dir) => dir.clone(),
        None => simulated(options.quick, options.seed)?,
    };
    timings.push(("data", started.elapsed().as_secs_f64()));
    let dataset = Dataset::load(&data, &OpenOptions { cache: CacheLocation::BesideDataset }).map_err(|errors| {
        let list: Vec<String> = errors.iter().map(|e| format!("  {e}")).collect();
        format!("{} problem(s) in {}:\n{}", errors.len(), data.display(), list.join("\n"))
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

    let t = Instant::now();
    let tr = fit_estimator("TR cross-fit", &EstimatorSettings::default(), &runs, j)?;
    let tr_seconds = t.elapsed().as_secs_f64();
    timings.push(("tr_cross_fit", tr_seconds));
    let t = Instant::now();
    let cnn_settings = EstimatorSettings::Cnn(cnn_settings(options.quick, info.width));
    let cnn = fit_estimator("CNN training (hold-out)", &cnn_settings, &runs, j)?;
    let cnn_seconds = t.elapsed().as_secs_f64();
    timings.push(("cnn_training", cnn_seconds));

    let t = Instant::now();
    let mut methods = Vec::new();
    // The paper's four methods, then vistr's extensions (issue 9).
    for (name, estimator, residuals, accumulation) in [
        ("vistr-gp", 0, ResidualKind::Mvgp, Accumulation::PerFrame),
        ("tr-iid", 0, ResidualKind::Iid, Accumulation::PerFrame),
        ("cnn-mvgp", 1, ResidualKind::Mvgp, Accumulation::PerFrame),
        ("cnn-iid", 1, ResidualKind::Iid, Accumulation::PerFrame),
        ("vistr-gp-mewma", 0, ResidualKind::Mvgp, Accumulation::Mewma { lambda: MEWMA_LAMBDA }),
        ("vistr-gp-cusum", 0, ResidualKind::Mvgp, Accumulation::Cusum { k: CUSUM_K }),
        ("tr-phase", 0, ResidualKind::Phase, Accumulation::PerFrame),
        ("tr-phase-mewma", 0, ResidualKind::Phase, Accumulation::Mewma { lambda: MEWMA_LAMBDA }),
        ("tr-phase-cusum", 0, ResidualKind::Phase, Accumulation::Cusum { k: CUSUM_K }),
        ("tr-phase-glr", 0, ResidualKind::Phase, Accumulation::Glr { window: GLR_WINDOW }),
        ("cnn-phase-cusum", 1, ResidualKind::Phase, Accumulation::Cusum { k: CUSUM_K }),
    ] {
        let (fitted, seconds) = if estimator == 0 { (&tr, tr_seconds) } else { (&cnn, cnn_seconds) };
        let settings =
            DetectorSettings { residuals, accumulation, threshold: options.threshold, ..DetectorSettings::paper() };
        let detector = settings
            .fit_on_estimates(model_info.clone(), &runs, fitted.clone(), seconds, &|_, _, _| {})
            .map_err(|e| format!("{name}: {e}"))?;
        methods.push(Method { name, estimator, detector });
    }
    timings.push(("residual_models", t.elapsed().as_secs_f64()));

    let t = Instant::now();
    let eval_runs: Vec<&Run> = dataset.runs().iter().filter(|r| !r.info().is_fit()).collect();
    let scores = score::score_runs(&eval_runs, &methods)?;
    timings.push(("detection", t.elapsed().as_secs_f64()));
    timings.push(("total", started.elapsed().as_secs_f64()));

    let mut report = Report::new(&dataset, &runs, [&tr, &cnn], &methods, &eval_runs, &scores, options, timings);
    std::fs::create_dir_all(&options.out).map_err(|e| format!("cannot create {}: {e}", options.out.display()))?;
    let figures = draw_figures(&options.out, &runs, [&tr, &cnn], &methods, &eval_runs, &scores, &info.joints)?;
    report.add_figures(&figures);
    report.write(&options.out)?;
    print!("{}", report.markdown());
    println!("wrote {}", options.out.display());
    Ok(())
}

/// Fits an estimator with its own residual source (cross-fit for TR, hold-out for the CNN).
fn fit_estimator(
    what: &str,
    settings: &EstimatorSettings,
    runs: &[TrainingRun],
    j: usize,
) -> Result<EstimatorFit, String> {
    let source = settings.default_source();
    let progress = bar(EstimatorSettings::fits(source, runs.len()) as u64, what);
    let fitted = settings.fit_for_residuals(runs, j, source, &|done, _| progress.set_position(done as u64));
    progress.finish_and_clear();
    fitted.map_err(|e| format!("{what}: {e}"))
}

/// The preset simulated once into `target/eval-data/<preset>-seed<seed>`, reused after.
pub(crate) fn simulated(quick: bool, seed: u64) -> Result<PathBuf, String> {
    let (preset, name) = if quick { (vistr_sim::Preset::Small, "small") } else { (vistr_sim::Preset::Paper, "paper") };
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap_or(Path::new("."));
    let root = workspace.join("target/eval-data").join(format!("{name}-seed{seed}"));
    if root.join("dataset.json").is_file() {
        return Ok(root);
    }
    if root.exists() {
        std::fs::remove_dir_all(&root).map_err(|e| format!("cannot clear {}: {e}", root.display()))?;
    }
    let progress = bar(0, &format!("simulating the {name} preset"));
    let result = vistr_sim::simulate(vistr_sim::SimConfig::preset(preset), seed, &root, |p| {
        progress.set_length(p.frames_total as u64);
        progress.set_position(p.frames_done as u64);
    });
    progress.finish_and_clear();
    result.map_err(|e| format!("simulation into {} failed: {e}", root.display()))?;
    Ok(root)
}

fn load_fit_runs(dataset: &Dataset) -> Result<Vec<TrainingRun>, String> {
    let fit: Vec<&Run> = dataset.fit_runs().collect();
    let progress = bar(fit.iter().map(|r| r.len()).sum::<usize>() as u64, "reading fit masks");
    let runs = fit.iter().map(|run| TrainingRun::from_run(run, || progress.inc(1))).collect::<Result<Vec<_>, _>>();
    progress.finish_and_clear();
    runs.map_err(|e| e.to_string())
}

/// The constant-profile replay runs, grouped by severity (ascending).
fn replay_groups(runs: &[&Run]) -> Vec<(f64, Vec<usize>)> {
    let mut groups: Vec<(f64, Vec<usize>)> = Vec::new();
    for (k, run) in runs.iter().enumerate() {
        let Some(a) = run.info().attack() else { continue };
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
) -> Result<Vec<String>, String> {
    let mut files = vec![figures::angles(out, runs, fitted, names)?];
    let groups = replay_groups(eval_runs);
    // The paper's method, its i.i.d. baseline and the phase-indexed CUSUM, side by side.
    let tr_methods: Vec<(usize, &Method)> = methods
        .iter()
        .enumerate()
        .filter(|(_, m)| ["vistr-gp", "tr-iid", "tr-phase-cusum"].contains(&m.name))
        .collect();
    for (severity, members) in &groups {
        let k = members[0];
        let name = format!("residuals-replay-{severity}cm.png");
        files.push(figures::residuals(out, eval_runs[k], &scores[k], &tr_methods, names, &name)?);
    }
    let method_names: Vec<&str> = methods.iter().map(|m| m.name).collect();
    // Per method and severity: the group's summary (alarm frequency on false data, delay from the deviation).
    let summaries: Vec<Vec<vistr_detect::AttackSummary>> = (0..methods.len())
        .map(|m| {
            groups
                .iter()
                .map(|(severity, ks)| {
                    let tallies: Vec<&vistr_detect::RunTally> =
                        ks.iter().map(|&k| &scores[k].methods[m].tally).collect();
                    vistr_detect::AttackSummary::from_runs("replay", "constant", Some(*severity), &tallies)
                })
                .collect()
        })
        .collect();
    let frequency: Vec<Vec<f64>> =
        summaries.iter().map(|g| g.iter().map(|s| s.deviating_alarm_frequency.unwrap_or(0.0)).collect()).collect();
    let delay: Vec<Vec<f64>> =
        summaries.iter().map(|g| g.iter().map(|s| s.deviation_delay_frames.unwrap_or(0.0)).collect()).collect();
    let false_alarm: Vec<f64> = (0..methods.len())
        .map(|m| {
            let nominal = eval_runs
                .iter()
                .zip(scores)
                .filter(|(r, _)| matches!(r.info().kind, vistr_data::RunKind::Nominal { .. }))
                .map(|(_, s)| &s.methods[m].tally);
            vistr_detect::false_alarm_rate(nominal).unwrap_or(0.0)
        })
        .collect();
    let severities: Vec<f64> = groups.iter().map(|g| g.0).collect();
    if !severities.is_empty() {
        files.push(figures::alarms(out, &severities, &frequency, &delay, &false_alarm, &method_names)?);
    }
    Ok(files.iter().filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect())
}
