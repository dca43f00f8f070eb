//! `cargo xtask far`: the false-alarm study of issue 16.
//!
//! For each preset and seed: the preset's nominal runs only (the 10 fit
//! runs, the 12 four-cycle holdout runs and the hour-long stream, at the run
//! indices the full preset gives them, so their frames are the full preset's),
//! each method fitted once with the bootstrap threshold (the
//! leave-one-run-out quantile it also computes is the rule it replaces), and
//! every holdout frame streamed through it. Reports per case the holdout
//! false-alarm rate at both thresholds, the hour-long stream's rate, its ARL0
//! (frames per false alarm) and its alarm episodes per hour, and the
//! bootstrap's expected rate with its interval.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail, ensure};
use rayon::prelude::*;
use serde_json::json;
use vistr_data::{CacheLocation, Dataset, OpenOptions, Run, RunKind};
use vistr_detect::{Detector, DetectorSettings, EstimatorSettings, FrameInput, ModelInfo, TrainingRun};
use vistr_sim::{Preset, RunKindSpec, SimConfig, Split};

/// What `cargo xtask far` was asked for.
pub struct FarOptions {
    /// The presets.
    pub presets: Vec<Preset>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The methods, by name (see [`METHODS`]).
    pub methods: Vec<String>,
    /// Where the report goes.
    pub out: PathBuf,
}

/// The methods the study can fit: the default, the paper's, the one-term
/// phase-indexed CUSUM and CNN + MVGP (the four).
pub const METHODS: [&str; 4] = ["default", "paper", "tr-phase-cusum", "cnn-mvgp"];

/// A burst of alarms closer together than this (frames) is one episode.
const EPISODE_GAP: usize = 30;

fn settings(method: &str, width: usize) -> Result<DetectorSettings> {
    Ok(match method {
        "default" => DetectorSettings::default(),
        "paper" => DetectorSettings::paper(),
        "tr-phase-cusum" => {
            DetectorSettings { estimator: EstimatorSettings::tensor_regression(1), ..DetectorSettings::default() }
        }
        "cnn-mvgp" => DetectorSettings {
            estimator: EstimatorSettings::Cnn(vistr_cnn::CnnSettings::for_width(width)),
            ..DetectorSettings::paper()
        },
        other => bail!("unknown method `{other}` (expected one of {})", METHODS.join(", ")),
    })
}

/// The preset's name as `vistr simulate --preset` spells it.
pub fn preset_name(preset: Preset) -> &'static str {
    match preset {
        Preset::Paper => "paper",
        Preset::PaperNoisy => "paper-noisy",
        Preset::PaperSam => "paper-sam",
        Preset::Small => "small",
    }
}

/// One case's measurement.
struct Case {
    preset: &'static str,
    seed: u64,
    method: String,
    /// Leave-one-run-out quantile (the rule replaced) and the bootstrap threshold.
    thresholds: [f64; 2],
    /// The bootstrap's expected rate on new data and its 90 % interval.
    expected: (f64, f64, f64),
    /// Holdout (4-cycle runs) rates at both thresholds, and runs alarming.
    holdout: [Rates; 2],
    /// The hour-long stream at both thresholds.
    hour: [Rates; 2],
    /// The thresholds that would have given exactly alpha: on the holdout runs, on the hour-long stream.
    oracle: [f64; 2],
    fit_seconds: f64,
}

#[derive(Clone, Copy, Default)]
struct Rates {
    frames: usize,
    alarms: usize,
    episodes: usize,
    runs: usize,
    runs_alarming: usize,
}

impl Rates {
    fn rate(&self) -> f64 {
        self.alarms as f64 / self.frames.max(1) as f64
    }

    fn add(&mut self, statistics: &[Option<f64>], h: f64) {
        let alarms: Vec<usize> =
            statistics.iter().enumerate().filter(|(_, s)| s.is_some_and(|s| s > h)).map(|(t, _)| t).collect();
        self.frames += statistics.iter().filter(|s| s.is_some()).count();
        self.alarms += alarms.len();
        self.episodes += alarms.iter().enumerate().filter(|&(i, &t)| i == 0 || t > alarms[i - 1] + EPISODE_GAP).count();
        self.runs += 1;
        self.runs_alarming += usize::from(!alarms.is_empty());
    }
}

/// Runs the study.
pub fn run(options: &FarOptions) -> Result<()> {
    std::fs::create_dir_all(&options.out).with_context(|| format!("cannot create {}", options.out.display()))?;
    let mut cases = Vec::new();
    for &preset in &options.presets {
        for &seed in &options.seeds {
            let data = nominal_data(preset, seed)?;
            // No mask cache: it would take 5 GB a dataset (the hour-long
            // stream), and each mask is decoded once for every method anyway.
            let dataset = Dataset::load(&data, &OpenOptions { cache: CacheLocation::Off }).map_err(|e| {
                anyhow!("{}: {}", data.display(), e.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("; "))
            })?;
            let fit: Vec<TrainingRun> =
                dataset.fit_runs().map(|r| TrainingRun::from_run(r, || {})).collect::<Result<_, _>>()?;
            let info = ModelInfo::of_dataset(dataset.info());
            let holdout: Vec<&Run> = dataset
                .runs()
                .iter()
                .filter(|r| matches!(r.info().kind, RunKind::Nominal { .. }) && !r.info().is_fit())
                .collect();
            let mut fitted = Vec::new();
            for method in &options.methods {
                let started = Instant::now();
                let detector = settings(method, info.width)?
                    .fit(info.clone(), &fit, &|_, _, _| {})
                    .with_context(|| format!("{} seed {seed}, {method}", preset_name(preset)))?;
                fitted.push((method.clone(), detector, started.elapsed().as_secs_f64()));
            }
            let detectors: Vec<&Detector> = fitted.iter().map(|(_, d, _)| d).collect();
            let per_run = holdout
                .iter()
                .map(|run| Ok((run.info().cycles >= 100, statistics(&detectors, run)?)))
                .collect::<Result<Vec<_>>>()?;
            for (m, (method, detector, fit_seconds)) in fitted.iter().enumerate() {
                let runs: Vec<(bool, &[Option<f64>])> =
                    per_run.iter().map(|(long, s)| (*long, s[m].as_slice())).collect();
                let case = measure(preset_name(preset), seed, method, detector, &runs, *fit_seconds);
                println!("{}", row(&case));
                cases.push(case);
            }
        }
    }
    write_report(&options.out, &cases)
}

/// Frames decoded together; the detectors then take them in parallel.
const CHUNK: usize = 512;

/// Per detector, the statistics of every frame of `run` (`None` where
/// degraded): each mask is decoded once for all detectors.
fn statistics(detectors: &[&Detector], run: &Run) -> Result<Vec<Vec<Option<f64>>>> {
    let mut streams = detectors.iter().map(|d| d.stream()).collect::<Vec<_>>();
    let mut out: Vec<Vec<Option<f64>>> = vec![Vec::with_capacity(run.len()); detectors.len()];
    for start in (0..run.len()).step_by(CHUNK) {
        let frames: Vec<usize> = (start..(start + CHUNK).min(run.len())).collect();
        let masks = frames.par_iter().map(|&k| run.mask(k)).collect::<Result<Vec<_>, _>>()?;
        streams.par_iter_mut().zip(out.par_iter_mut()).for_each(|(stream, out)| {
            for (&k, mask) in frames.iter().zip(&masks) {
                let input = FrameInput { mask, reported: run.reported().frame(k), time_s: run.times()[k] };
                out.push(stream.push(input).statistic);
            }
        });
    }
    Ok(out)
}

fn measure(
    preset: &'static str,
    seed: u64,
    method: &str,
    detector: &Detector,
    per_run: &[(bool, &[Option<f64>])],
    fit_seconds: f64,
) -> Case {
    let threshold = detector.threshold();
    let bootstrap = threshold.bootstrap.as_ref();
    let thresholds = [threshold.calibration.quantile, threshold.value];
    let alpha = threshold.alpha;
    let quantile_of = |long: bool| {
        let mut v: Vec<f64> =
            per_run.iter().filter(|(l, _)| *l == long).flat_map(|(_, s)| s.iter().flatten().copied()).collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() { f64::NAN } else { v[v.len() - 1 - ((alpha * v.len() as f64) as usize).min(v.len() - 1)] }
    };
    let oracle = [quantile_of(false), quantile_of(true)];
    let mut holdout_rates = [Rates::default(); 2];
    let mut hour = [Rates::default(); 2];
    for (long, s) in per_run {
        for (k, h) in thresholds.iter().enumerate() {
            if *long { hour[k].add(s, *h) } else { holdout_rates[k].add(s, *h) }
        }
    }
    Case {
        preset,
        seed,
        method: method.to_string(),
        thresholds,
        expected: bootstrap
            .map_or((f64::NAN, f64::NAN, f64::NAN), |b| (b.expected_rate, b.rate_interval.0, b.rate_interval.1)),
        holdout: holdout_rates,
        hour,
        oracle,
        fit_seconds,
    }
}

/// The preset's nominal runs, simulated once into `target/far-data/<preset>-seed<seed>`.
fn nominal_data(preset: Preset, seed: u64) -> Result<PathBuf> {
    let root = Path::new("target/far-data").join(format!("{}-seed{seed}", preset_name(preset)));
    if root.join("dataset.json").is_file() {
        return Ok(root);
    }
    if root.exists() {
        std::fs::remove_dir_all(&root).with_context(|| format!("cannot clear {}", root.display()))?;
    }
    let mut config = SimConfig::preset(preset);
    // Only nominal runs, and only at the front of the list: the simulator keys
    // its random streams by run index, so these are the full preset's frames.
    let keep = config.runs.iter().take_while(|r| matches!(r.kind, RunKindSpec::Nominal { .. })).count();
    config.runs.truncate(keep);
    ensure!(
        config.runs.iter().any(|r| matches!(r.kind, RunKindSpec::Nominal { split: Split::Holdout })),
        "the {} preset has no holdout runs before its first attack",
        preset_name(preset)
    );
    let progress = crate::progress::bar(0, &format!("simulating {} seed {seed}", preset_name(preset)));
    let result = vistr_sim::simulate(config, seed, &root, |p| {
        progress.set_length(p.frames_total as u64);
        progress.set_position(p.frames_done as u64);
    });
    progress.finish_and_clear();
    result.with_context(|| format!("simulation into {} failed", root.display()))?;
    Ok(root)
}

fn row(c: &Case) -> String {
    let [hb, ha] = c.holdout;
    let [ob, oa] = c.hour;
    format!(
        "| {} | {} | {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.4} ({:.4}-{:.4}) | {:.4} / **{:.4}** | {}/{} / {}/{} | {:.4} / **{:.4}** | {} / {} | {:.1} / {:.1} | {:.0} |",
        c.preset,
        c.seed,
        c.method,
        c.thresholds[0],
        c.thresholds[1],
        c.oracle[0],
        c.oracle[1],
        c.expected.0,
        c.expected.1,
        c.expected.2,
        hb.rate(),
        ha.rate(),
        hb.runs_alarming,
        hb.runs,
        ha.runs_alarming,
        ha.runs,
        ob.rate(),
        oa.rate(),
        arl0(ob),
        arl0(oa),
        episodes_per_hour(ob),
        episodes_per_hour(oa),
        c.fit_seconds
    )
}

fn arl0(r: Rates) -> String {
    if r.alarms == 0 { format!("> {}", r.frames) } else { format!("{:.0}", r.frames as f64 / r.alarms as f64) }
}

fn episodes_per_hour(r: Rates) -> f64 {
    r.episodes as f64 * 108_000.0 / r.frames.max(1) as f64
}

const HEADER: &str = "| preset | seed | method | threshold: leave-one-out / bootstrap | exact-alpha threshold: holdout / hour | bootstrap's expected rate (90 % interval) | holdout rate: before / after | holdout runs alarming: before / after | hour-long stream rate: before / after | ARL0 (frames): before / after | alarm episodes per hour: before / after | fit s |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";

fn write_report(out: &Path, cases: &[Case]) -> Result<()> {
    let mut md = String::from(
        "# False-alarm study (`cargo xtask far`)\n\nBefore: the leave-one-run-out empirical quantile (the rule vistr used until issue 16); after: the bootstrap threshold (vistr's default). Rates per tested frame at alpha = 0.005.\n\n",
    );
    md.push_str(HEADER);
    for c in cases {
        md.push_str(&row(c));
        md.push('\n');
    }
    // Per method: the worst and the mean over cases.
    let _ = writeln!(
        md,
        "\n| method | cases | holdout rate, mean before / after | holdout rate, worst before / after | hour rate, mean before / after | hour rate, worst before / after |\n|---|---|---|---|---|---|"
    );
    let mut methods: Vec<&str> = cases.iter().map(|c| c.method.as_str()).collect();
    methods.dedup();
    methods.sort_unstable();
    methods.dedup();
    for m in methods {
        let of: Vec<&Case> = cases.iter().filter(|c| c.method == m).collect();
        let stat = |f: &dyn Fn(&Case) -> f64| {
            let v: Vec<f64> = of.iter().map(|c| f(c)).collect();
            (v.iter().sum::<f64>() / v.len() as f64, v.iter().copied().fold(0.0, f64::max))
        };
        let (hb, hbw) = stat(&|c| c.holdout[0].rate());
        let (ha, haw) = stat(&|c| c.holdout[1].rate());
        let (ob, obw) = stat(&|c| c.hour[0].rate());
        let (oa, oaw) = stat(&|c| c.hour[1].rate());
        let _ = writeln!(
            md,
            "| {m} | {} | {hb:.4} / {ha:.4} | {hbw:.4} / {haw:.4} | {ob:.4} / {oa:.4} | {obw:.4} / {oaw:.4} |",
            of.len()
        );
    }
    let json: Vec<serde_json::Value> = cases
        .iter()
        .map(|c| {
            let rates = |r: &[Rates; 2]| {
                json!({"before": {"rate": r[0].rate(), "frames": r[0].frames, "alarms": r[0].alarms, "episodes": r[0].episodes, "runs_alarming": r[0].runs_alarming, "runs": r[0].runs},
                       "after": {"rate": r[1].rate(), "frames": r[1].frames, "alarms": r[1].alarms, "episodes": r[1].episodes, "runs_alarming": r[1].runs_alarming, "runs": r[1].runs}})
            };
            json!({
                "preset": c.preset, "seed": c.seed, "method": c.method,
                "threshold_leave_one_out": c.thresholds[0], "threshold_bootstrap": c.thresholds[1], "oracle_threshold_holdout": c.oracle[0], "oracle_threshold_hour": c.oracle[1],
                "expected_rate": c.expected.0, "expected_interval": [c.expected.1, c.expected.2],
                "holdout": rates(&c.holdout), "hour": rates(&c.hour), "fit_seconds": c.fit_seconds,
            })
        })
        .collect();
    write_atomically(&out.join("far.md"), &md)?;
    write_atomically(&out.join("far.json"), &serde_json::to_string_pretty(&json)?)?;
    println!("wrote {}", out.join("far.md").display());
    Ok(())
}

/// Writes `text` to a temporary file beside `path`, then renames it into place.
fn write_atomically(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}
