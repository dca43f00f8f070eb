//! Streams the evaluation runs through every detector at once: masks are
//! decoded once and each estimator runs once per frame (the CNN in batches).

use anyhow::Result;
use rayon::prelude::*;
use vistr_data::{Mask, Run};
use vistr_detect::{Detector, Estimator, FrameInput, FrameReport, StateEstimator};
use vistr_eval::{RunTally, metrics};

use super::{EvalEstimator, Method};

/// Frames decoded and estimated together.
const CHUNK: usize = 256;

/// Alarms closer together than this (frames) belong to one episode.
pub const EPISODE_GAP: u64 = 30;

/// One method's scores on one run.
#[derive(Clone, Debug)]
pub struct MethodRun {
    /// Alarms, delays.
    pub tally: RunTally,
    /// Sum over tested frames of the NLL (degree units).
    pub nll: f64,
    /// Sum over tested frames of `½ log|Σ̂_t|` (degree units).
    pub log_vol: f64,
    /// Tested frames.
    pub tested: u64,
    /// Per frame (for figures): statistic, residual, predictive mean, predictive sd (degrees).
    pub series: Vec<FrameSeries>,
    /// Bursts of alarms (an alarm after at least [`EPISODE_GAP`] frames without one).
    pub alarm_episodes: u64,
    /// The last frame that alarmed.
    pub last_alarm: Option<u64>,
    /// Over the false-data frames of replay runs, per joint: `Σ (â − m̂ − â_nominal)·δ`
    /// and `Σ δ²`, with `δ` = executed − reported angles (the physical
    /// deviation) and `â − â_nominal = −(r − m̂)`: the estimate's gain on the
    /// deviation against the predictive mean.
    pub gain: Vec<(f64, f64)>,
}

/// What a figure needs of one frame.
#[derive(Clone, Debug, Default)]
pub struct FrameSeries {
    /// `g_t`.
    pub statistic: Option<f64>,
    /// Whether the frame raised an alarm (either channel).
    pub alarm: bool,
    /// Residual, degrees.
    pub residual: Option<Vec<f64>>,
    /// Predictive mean, degrees.
    pub mean: Option<Vec<f64>>,
    /// Predictive sd per joint, degrees.
    pub sd: Option<Vec<f64>>,
}

/// A run's scores under every method.
#[derive(Clone, Debug)]
pub struct RunScores {
    /// Per method, in the order of `methods`.
    pub methods: Vec<MethodRun>,
}

/// Scores every run (in parallel over runs).
pub fn score_runs(runs: &[&Run], methods: &[Method], estimators: &[EvalEstimator]) -> Result<Vec<RunScores>> {
    let limit = metrics::false_data_limit_deg(runs);
    let frames: usize = runs.iter().map(|r| r.len()).sum();
    let progress = crate::progress::bar(frames as u64, &format!("detecting ({} methods)", methods.len()));
    let scores = runs.par_iter().map(|run| score_run(run, methods, estimators, limit, &progress)).collect();
    progress.finish_and_clear();
    scores
}

fn score_run(
    run: &Run,
    methods: &[Method],
    estimators: &[EvalEstimator],
    limit: Option<f64>,
    progress: &indicatif::ProgressBar,
) -> Result<RunScores> {
    let class = super::RunClass::of(run);
    // NLL and log-VOL on the holdout runs; per-frame series where a figure or
    // the early-alarm chances need them (not the hour-long stream).
    let nominal = class == super::RunClass::Holdout;
    let keep_series = !matches!(class, super::RunClass::Long | super::RunClass::Fault);
    let mut streams = methods.iter().map(|m| m.detector.stream()).collect::<Vec<_>>();
    let j = methods[0].detector.joints();
    let replay = run.info().attack().is_some_and(|a| a.kind == vistr_data::AttackKind::Replay);
    let mut out: Vec<MethodRun> = methods
        .iter()
        .map(|_| MethodRun {
            tally: RunTally::of_run(run),
            nll: 0.0,
            log_vol: 0.0,
            tested: 0,
            series: Vec::new(),
            alarm_episodes: 0,
            last_alarm: None,
            gain: vec![(0.0, 0.0); j],
        })
        .collect();
    // Each estimator's deployed model (from any of its methods).
    let deployed: Vec<&Estimator> = (0..estimators.len())
        .map(|e| {
            &methods
                .iter()
                .find(|m| m.estimator() == e)
                .expect("every estimator is evaluated")
                .detector
                .parts()
                .estimator
        })
        .collect();
    let mut masks = run.masks();
    let mut k = 0usize;
    loop {
        let chunk: Vec<Mask> = masks.by_ref().take(CHUNK).collect::<Result<_, _>>()?;
        if chunk.is_empty() {
            break;
        }
        // An estimator on cleaned masks is left to its streams, which clean
        // each frame (with their own state) before estimating it.
        let estimates: Vec<Vec<Vec<f64>>> = deployed
            .iter()
            .zip(estimators)
            .map(
                |(model, e)| {
                    if e.cleanup.is_none() { estimate_batch(model, &chunk, j) } else { vec![Vec::new(); chunk.len()] }
                },
            )
            .collect();
        for (i, mask) in chunk.iter().enumerate() {
            let input = FrameInput { mask, reported: run.reported().frame(k), time_s: run.times()[k] };
            let deviating = metrics::is_false_data(run, k, limit);
            // The physical deviation δ = executed − reported, on replays' false-data frames.
            let delta: Option<Vec<f64>> = (replay && deviating)
                .then(|| run.truth())
                .flatten()
                .map(|truth| truth.frame(k).iter().zip(run.reported().frame(k)).map(|(a, b)| a - b).collect());
            for (m, method) in methods.iter().enumerate() {
                let estimate = &estimates[method.estimator()][i];
                let report = if estimate.is_empty() {
                    streams[m].push(input)
                } else {
                    streams[m].push_estimated(input, estimate)
                };
                record(&mut out[m], k, &report, deviating, nominal, keep_series, &method.detector);
                if let (Some(delta), Some(r), Some(mean)) = (&delta, &report.residual, &report.predictive_mean) {
                    for (c, g) in out[m].gain.iter_mut().enumerate() {
                        g.0 -= (r[c] - mean[c]) * delta[c];
                        g.1 += delta[c] * delta[c];
                    }
                }
            }
            k += 1;
        }
        progress.inc(chunk.len() as u64);
    }
    Ok(RunScores { methods: out })
}

/// Estimates of a chunk of masks (radians); an empty row where the estimator
/// refused a mask (the stream then reports the frame itself).
fn estimate_batch(estimator: &Estimator, masks: &[Mask], j: usize) -> Vec<Vec<f64>> {
    if let Estimator::Cnn(model) = estimator {
        let (h, w) = model.mask_size();
        if masks.iter().all(|m| (m.height(), m.width()) == (h, w))
            && let Ok(rows) = model.predict_batch(masks)
        {
            return rows.rows().map(<[f64]>::to_vec).collect();
        }
    }
    masks
        .iter()
        .map(|mask| {
            let mut e = vec![0.0; j];
            if estimator.estimate_into(mask, &mut e).is_ok() { e } else { Vec::new() }
        })
        .collect()
}

fn record(
    out: &mut MethodRun,
    k: usize,
    report: &FrameReport,
    deviating: bool,
    nominal: bool,
    keep_series: bool,
    detector: &Detector,
) {
    out.tally.add(k as u64, report, deviating);
    if report.alarm {
        let k = k as u64;
        if out.last_alarm.is_none_or(|last| k > last + EPISODE_GAP) {
            out.alarm_episodes += 1;
        }
        out.last_alarm = Some(k);
    }
    let deg = |v: &Option<Vec<f64>>| v.as_ref().map(|v| v.iter().map(|x| x.to_degrees()).collect::<Vec<f64>>());
    let sd = deg(&report.predictive_sd);
    if let (Some(r), Some(mean), Some(sd)) = (&report.residual, &report.predictive_mean, &sd)
        && nominal
        && report.statistic.is_some()
    {
        // The predictive's own Mahalanobis term (the tested statistic may be
        // an accumulated one), in degree units: Σ̂_t = D_t C D_t.
        let j = sd.len();
        let u: Vec<f64> = r.iter().zip(mean).zip(sd).map(|((a, b), s)| (a - b).to_degrees() / s).collect();
        let c = detector.correlation_inverse();
        let g =
            (0..j).map(|a| u[a] * c[a * j..(a + 1) * j].iter().zip(&u).map(|(s, x)| s * x).sum::<f64>()).sum::<f64>();
        let half_log_vol = sd.iter().map(|s| s.ln()).sum::<f64>() + detector.half_log_det_correlation();
        out.log_vol += half_log_vol;
        out.nll += 0.5 * j as f64 * (2.0 * std::f64::consts::PI).ln() + half_log_vol + 0.5 * g;
        out.tested += 1;
    }
    if !keep_series {
        return;
    }
    out.series.push(FrameSeries {
        statistic: report.statistic,
        alarm: report.alarm,
        residual: deg(&report.residual),
        mean: deg(&report.predictive_mean),
        sd,
    });
}
