//! `report.json` (schema `vistr-eval/1`) and `report.md`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde_json::{Value, json};
use vistr_data::{Dataset, Run, RunKind, Split, model_file};
use vistr_detect::TrainingRun;
use vistr_detect::summary::estimate_errors_deg;
use vistr_eval::metrics::{self, AttackGroup};
use vistr_eval::{RunTally, arl0_frames, attack_summaries, false_alarm_rate};

use super::score::RunScores;
use super::{EvalEstimator, EvalOptions, Method, RunClass, cnn_settings};

/// The paper's published figures (its Tables 2 and 3), for comparison.
const PAPER_METHODS: [(&str, f64, f64); 4] =
    [("vistr-gp", 4.67, -9.85), ("tr-iid", 4.75, -3.76), ("cnn-mvgp", 6.50, -3.92), ("cnn-iid", 10.14, 1.63)];

/// The evaluation's results.
pub struct Report {
    json: Value,
    markdown: String,
}

impl Report {
    /// Assembles the report.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        dataset: &Dataset,
        fit_runs: &[TrainingRun],
        estimators: &[EvalEstimator],
        methods: &[Method],
        eval_runs: &[&Run],
        scores: &[RunScores],
        options: &EvalOptions,
        timings: Vec<(&str, f64)>,
    ) -> Self {
        let info = dataset.info();
        let j = info.joint_count();
        let count = |f: &dyn Fn(&Run) -> bool| dataset.runs().iter().filter(|r| f(r)).count();
        let class =
            |c: RunClass| count(&|r| r.info().kind != (RunKind::Nominal { split: Split::Fit }) && RunClass::of(r) == c);
        let holdout = class(RunClass::Holdout);
        let attacks = class(RunClass::Attack);
        let in_class =
            |c: RunClass| -> Vec<usize> { (0..eval_runs.len()).filter(|&k| RunClass::of(eval_runs[k]) == c).collect() };
        let long_runs = in_class(RunClass::Long);
        let attack_runs = in_class(RunClass::Attack);
        let attack_run_refs: Vec<&Run> = attack_runs.iter().map(|&k| eval_runs[k]).collect();
        let mut estimator_values = serde_json::Map::new();
        for e in estimators {
            let (name, fitted) = (e.name, &e.fit);
            let fit_runs = e.runs(fit_runs);
            let out_of_sample = fitted.out_of_sample_runs(fit_runs);
            let in_sample = fitted.in_sample_runs(fit_runs);
            let (rmse, mae) = estimate_errors_deg(&out_of_sample);
            let (in_rmse, in_mae) = estimate_errors_deg(&in_sample);
            estimator_values.insert(
                name.to_string(),
                json!({
                    "rmse_deg": rmse, "mae_deg": mae, "rmse_deg_mean": mean(&rmse), "mae_deg_mean": mean(&mae),
                    "in_sample_rmse_deg_mean": mean(&in_rmse), "in_sample_mae_deg_mean": mean(&in_mae),
                    "in_sample_rmse_deg": in_rmse, "in_sample_mae_deg": in_mae,
                    "out_of_sample": fitted.source.describe(fit_runs.len()),
                    "out_of_sample_runs": out_of_sample.len(), "in_sample_runs": in_sample.len(),
                    "description": fitted.estimator.describe(),
                    "what": e.what, "mask_cleanup": e.cleanup.describe(),
                    "paper_rmse_mae_deg": e.paper.map(|(r, m)| [r, m]),
                    "gain_method": e.gain_method,
                }),
            );
        }
        let mut method_values = serde_json::Map::new();
        for (m, method) in methods.iter().enumerate() {
            let tallies: Vec<&RunTally> = scores.iter().map(|s| &s.methods[m].tally).collect();
            // The holdout false-alarm rate: nominal runs with a healthy camera, not the long stream.
            let nominal: Vec<&RunTally> = eval_runs
                .iter()
                .zip(&tallies)
                .filter(|(r, _)| RunClass::of(r) == RunClass::Holdout)
                .map(|(_, t)| *t)
                .collect();
            let clean: Vec<&RunTally> = eval_runs
                .iter()
                .zip(&tallies)
                .filter(|(r, _)| matches!(RunClass::of(r), RunClass::Holdout | RunClass::Long | RunClass::Attack))
                .map(|(_, t)| *t)
                .collect();
            let long: Vec<&RunTally> = long_runs.iter().map(|&k| tallies[k]).collect();
            let long_frames: u64 = long.iter().map(|t| t.clean.0).sum();
            let long_episodes: u64 = long_runs.iter().map(|&k| scores[k].methods[m].alarm_episodes).sum();
            let attack_tallies: Vec<&RunTally> = attack_runs.iter().map(|&k| tallies[k]).collect();
            let tested: u64 = scores.iter().map(|s| s.methods[m].tested).sum();
            let nll = scores.iter().map(|s| s.methods[m].nll).sum::<f64>() / tested.max(1) as f64;
            let log_vol = scores.iter().map(|s| s.methods[m].log_vol).sum::<f64>() / tested.max(1) as f64;
            let parts = method.detector.parts();
            let gain_sums: Vec<(f64, f64)> = (0..j)
                .map(|c| {
                    scores.iter().fold((0.0, 0.0), |a, s| (a.0 + s.methods[m].gain[c].0, a.1 + s.methods[m].gain[c].1))
                })
                .collect();
            let gain: Vec<Option<f64>> = gain_sums.iter().map(|&(n, d)| (d > 0.0).then(|| n / d)).collect();
            let (n, d) = gain_sums.iter().fold((0.0, 0.0), |a, g| (a.0 + g.0, a.1 + g.1));
            method_values.insert(
                method.name().to_string(),
                json!({
                    "estimator": estimators[method.estimator()].name,
                    "image_channel": parts.image.as_ref().map(|c| c.describe()),
                    "residuals": parts.residuals.name(),
                    "nll": nll, "log_vol": log_vol, "nll_frames": tested,
                    "threshold": parts.threshold.value, "chi2_threshold": parts.threshold.chi2,
                    "false_alarm_rate": false_alarm_rate(nominal.iter().copied()),
                    "arl0_frames": arl0_frames(nominal.iter().copied()),
                    "false_alarm_rate_all_clean_frames": false_alarm_rate(clean.iter().copied()),
                    "long_stream": (!long.is_empty()).then(|| json!({
                        "frames": long_frames,
                        "false_alarm_rate": false_alarm_rate(long.iter().copied()),
                        "arl0_frames": arl0_frames(long.iter().copied()),
                        "alarm_episodes": long_episodes,
                        "alarm_episodes_per_hour": long_episodes as f64 * 3600.0 * info.fps / long_frames.max(1) as f64,
                    })),
                    "threshold_rule": parts.threshold.rule.name(),
                    "threshold_leave_one_out": parts.threshold.calibration.quantile,
                    "bootstrap": parts.threshold.bootstrap.as_ref().map(|b| json!({
                        "model_threshold": b.model_threshold, "confidence": b.confidence,
                        "expected_rate": b.expected_rate, "rate_interval": [b.rate_interval.0, b.rate_interval.1],
                        "draw_thresholds_10_50_90": b.draw_thresholds,
                    })),
                    "attacks": attack_groups(&attack_run_refs, &attack_tallies, &early_alarms(eval_runs, scores, m)),
                    "camera_faults": camera_faults(eval_runs, &tallies),
                    "residual_model": parts.residuals.describe(),
                    "tested_statistic": parts.accumulation.describe(),
                    "deviation_gain": gain,
                    "deviation_gain_pooled": (d > 0.0).then(|| n / d),
                }),
            );
        }
        let settings = cnn_settings(options.quick, info.width);
        let json = json!({
            "schema": "vistr-eval/1",
            "dataset": {
                "robot": info.robot, "joints": info.joints, "height": info.height, "width": info.width,
                "cycle_length": info.cycle_length, "fit_runs": fit_runs.len(), "holdout_runs": holdout,
                "holdout_frames": in_class(RunClass::Holdout).iter().map(|&k| eval_runs[k].len()).sum::<usize>(),
                "long_stream_frames": long_runs.iter().map(|&k| eval_runs[k].len()).sum::<usize>(),
                "fault_runs": class(RunClass::Fault), "blinded_attack_runs": class(RunClass::BlindedAttack),
                "attack_runs": attacks, "path": dataset.root().display().to_string(),
                "simulated_seed": options.data.is_none().then_some(options.seed),
                "false_data_limit_deg": metrics::false_data_limit_deg(eval_runs),
                "clean_false_data_mean_deg": clean_false_data_mean_deg(eval_runs),
            },
            "alpha": methods[0].detector.threshold().alpha,
            "threshold_rule": options.threshold.name(),
            "cnn_settings": {
                "downsample": settings.downsample, "frame_stride": settings.frame_stride,
                "batch_size": settings.batch_size, "learning_rate": settings.learning_rate,
                "max_epochs": settings.max_epochs, "patience": settings.patience,
            },
            "estimators": estimator_values,
            "estimator_order": estimators.iter().map(|e| e.name).collect::<Vec<_>>(),
            "methods": method_values,
            "method_order": methods.iter().map(|m| m.name()).collect::<Vec<_>>(),
            "timings_s": timings.iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
        });
        let markdown = markdown(&json);
        Self { json, markdown }
    }

    /// Lists the figures in both files.
    pub fn add_figures(&mut self, files: &[String]) {
        self.json["figures"] = json!(files);
        let _ = writeln!(self.markdown, "\n## Figures\n");
        for f in files {
            let _ = writeln!(self.markdown, "![{f}]({f})\n");
        }
    }

    /// The attacker who knows the detector: each method's envelope.
    pub fn add_stealth(&mut self, reports: &[super::stealth::StealthReport]) {
        self.json["stealth"] = reports.iter().map(|r| (r.method.clone(), r.json())).collect();
        let _ = writeln!(
            self.markdown,
            "\n## The attacker who knows the detector\n\nThe largest false data on the reported angles that adds no alarm to a held-out nominal stretch of 1, 10 or 100 cycles, for an attacker who knows every fitted part of the detector and the camera's noise (docs/detector.md, \"The attacker who knows the detector\"). Not in `--quick`.\n"
        );
        for r in reports {
            self.markdown.push_str(&r.markdown());
        }
    }

    /// `report.md`.
    pub fn markdown(&self) -> &str {
        &self.markdown
    }

    /// Writes `report.json` and `report.md` into `out` (each atomically).
    pub fn write(&self, out: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(&self.json)?;
        model_file::write_atomically(&out.join("report.json"), text.as_bytes())?;
        model_file::write_atomically(&out.join("report.md"), self.markdown.as_bytes())?;
        Ok(())
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// One run's first alarm after the onset that came before its deviation
/// passed the false-data limit.
#[derive(Clone, Copy, Debug)]
struct EarlyAlarm {
    /// Frames from the onset to the alarm, inclusive.
    frames: u64,
    /// The share of nominal windows that long holding an alarm: small values
    /// mean the alarm is not chance.
    chance: f64,
    /// The mean over the frames from the onset to the alarm of `max_j
    /// |reported − truth|` (degrees): above the clean frames' mean, the
    /// attack was already acting when the alarm came.
    false_data_mean_deg: Option<f64>,
}

/// Per attack group, the runs that alarmed after the onset but before their
/// deviation passed the false-data limit, with the chance that a nominal run
/// alarms within as many frames (from the holdout nominal runs' alarms of
/// method `m`) and the size of the false data at the alarm.
fn early_alarms(
    runs: &[&Run],
    scores: &[RunScores],
    m: usize,
) -> std::collections::BTreeMap<AttackGroup, Vec<EarlyAlarm>> {
    let nominal: Vec<Vec<bool>> = runs
        .iter()
        .zip(scores)
        .filter(|(r, _)| RunClass::of(r) == RunClass::Holdout)
        .map(|(_, s)| s.methods[m].series.iter().map(|f| f.alarm).collect())
        .collect();
    let mut out: std::collections::BTreeMap<AttackGroup, Vec<EarlyAlarm>> = Default::default();
    for (run, s) in runs.iter().zip(scores).filter(|(r, _)| RunClass::of(r) == RunClass::Attack) {
        let tally = &s.methods[m].tally;
        let (Some(key), Some(onset), Some(alarm)) =
            (metrics::attack_group(run), tally.onset, tally.first_alarm_after_onset)
        else {
            continue;
        };
        if tally.alarmed_before_deviation() {
            let frames = alarm - onset + 1;
            out.entry(key).or_default().push(EarlyAlarm {
                frames,
                chance: chance_within(&nominal, frames as usize),
                false_data_mean_deg: run.truth().map(|truth| {
                    let sum: f64 = (onset..=alarm).map(|k| metrics::false_data_deg(run, truth, k as usize)).sum();
                    sum / frames as f64
                }),
            });
        }
    }
    out
}

/// The mean over the frames of the nominal `runs` of `max_j |reported −
/// truth|` (degrees): the encoder noise an early alarm's false data is read
/// against. `None` without truth.
fn clean_false_data_mean_deg(runs: &[&Run]) -> Option<f64> {
    let sizes: Vec<f64> = runs
        .iter()
        .filter(|r| RunClass::of(r) == RunClass::Holdout)
        .filter_map(|r| r.truth().map(|truth| (r, truth)))
        .flat_map(|(r, truth)| (0..r.len()).map(move |k| metrics::false_data_deg(r, truth, k)))
        .collect();
    (!sizes.is_empty()).then(|| sizes.iter().sum::<f64>() / sizes.len() as f64)
}

/// The share of windows of `length` consecutive frames of the `nominal`
/// alarm sequences that hold at least one alarm.
fn chance_within(nominal: &[Vec<bool>], length: usize) -> f64 {
    let (mut windows, mut alarmed) = (0usize, 0usize);
    for alarms in nominal {
        // next[t]: the first alarm at or after t.
        let mut next = vec![usize::MAX; alarms.len() + 1];
        for t in (0..alarms.len()).rev() {
            next[t] = if alarms[t] { t } else { next[t + 1] };
        }
        let starts = alarms.len().saturating_sub(length - 1);
        for (start, first) in next.iter().take(starts).enumerate() {
            windows += 1;
            alarmed += usize::from(*first < start + length);
        }
    }
    if windows == 0 { f64::NAN } else { alarmed as f64 / windows as f64 }
}

/// The attack groups of `runs`, as the schema's `attacks` list.
fn attack_groups(
    runs: &[&Run],
    tallies: &[&RunTally],
    early: &std::collections::BTreeMap<AttackGroup, Vec<EarlyAlarm>>,
) -> Vec<Value> {
    attack_summaries(runs, tallies)
        .into_iter()
        .map(|s| {
            let key: AttackGroup = (s.kind.clone(), s.profile.clone(), s.severity_cm.map(f64::to_bits));
            let early: Vec<Value> = early
                .get(&key)
                .map(|alarms| {
                    alarms
                        .iter()
                        .map(|a| json!({"frames": a.frames, "chance": a.chance, "false_data_mean_deg": a.false_data_mean_deg}))
                        .collect()
                })
                .unwrap_or_default();
            json!({
                "type": s.kind, "profile": s.profile, "severity_cm": s.severity_cm, "runs": s.runs,
                "detected_runs": s.detected_runs, "alarm_frequency": s.alarm_frequency,
                "false_data_alarm_frequency": s.deviating_alarm_frequency, "false_data_frames": s.deviating_frames,
                "detection_delay_frames": s.detection_delay_frames,
                "detected_in_deviation_runs": s.detected_in_deviation_runs,
                "alarmed_before_deviation_runs": s.alarmed_before_deviation_runs,
                "alarmed_in_deviation_runs": s.alarmed_in_deviation_runs,
                "early_alarms": early,
                "deviation_delay_frames": s.deviation_delay_frames,
            })
        })
        .collect()
}

fn num(v: &Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.3}"))
}

fn delay(v: &Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.1}"))
}

fn rate(v: &Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.4}"))
}

fn markdown(r: &Value) -> String {
    let mut md = String::new();
    let d = &r["dataset"];
    let _ = writeln!(md, "# vistr evaluation\n");
    let _ = writeln!(
        md,
        "Dataset `{}`: {}, {} x {} masks, T = {}, {} fit runs, {} holdout runs, {} attack runs. \
         alpha = {}, thresholds {} (equal empirical false-alarm rate on leave-run-out nominal data when calibrated).\n",
        d["path"].as_str().unwrap_or(""),
        d["robot"].as_str().unwrap_or(""),
        d["height"],
        d["width"],
        d["cycle_length"],
        d["fit_runs"],
        d["holdout_runs"],
        d["attack_runs"],
        r["alpha"],
        r["threshold_rule"].as_str().unwrap_or("")
    );
    let joints: Vec<String> = d["joints"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_str()).map(String::from).collect())
        .unwrap_or_default();
    let _ = writeln!(md, "## State estimators: joint-angle error (degrees)\n");
    let _ = writeln!(
        md,
        "| estimator | out of sample | {} | mean RMSE | mean MAE | in-sample mean RMSE / MAE | paper (in sample) RMSE / MAE | gain on the physical deviation |",
        joints.iter().map(|j| format!("RMSE {j}")).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(md, "|---|---|{}---|---|---|---|---|", "---|".repeat(joints.len()));
    let estimator_order: Vec<&str> =
        r["estimator_order"].as_array().into_iter().flatten().filter_map(|v| v.as_str()).collect();
    for name in estimator_order {
        let e = &r["estimators"][name];
        let phased = e["gain_method"].as_str().unwrap_or("");
        let paper = match e["paper_rmse_mae_deg"].as_array() {
            Some(p) => format!("{} / {}", num(&p[0]), num(&p[1])),
            None => "–".to_string(),
        };
        let per_joint: Vec<String> = e["rmse_deg"].as_array().map(|a| a.iter().map(num).collect()).unwrap_or_default();
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {} | {} / {} | {paper} | {} |",
            e["out_of_sample"].as_str().unwrap_or(""),
            per_joint.join(" | "),
            num(&e["rmse_deg_mean"]),
            num(&e["mae_deg_mean"]),
            num(&e["in_sample_rmse_deg_mean"]),
            num(&e["in_sample_mae_deg_mean"]),
            num(&r["methods"][phased]["deviation_gain_pooled"])
        );
    }
    let _ = writeln!(
        md,
        "\nThe gain is the share of the physical deviation (executed − reported angles, from `truth.csv`, on the replays' false-data frames) that the estimate passes on, `Σ (â − m̂)·δ / Σ δ²` pooled over joints, against the phase-indexed model's nominal mean `m̂` (from each estimator's phase-indexed method); 1 passes all of it. `tr-clean` is TR fitted and run on masks cleaned by a causal 3-frame temporal median, a 3 x 3 opening and a closing; `tr3` is TR with 3 bilinear terms (the paper's model has 1)."
    );
    let order: Vec<&str> = r["method_order"].as_array().into_iter().flatten().filter_map(|v| v.as_str()).collect();
    let _ = writeln!(md, "\n## Residual models on the holdout runs\n");
    let _ = writeln!(
        md,
        "The paper's four methods, then vistr's extensions: `vistr-gp-mewma` tests the MEWMA (lambda 0.1) and `vistr-gp-cusum` Crosier's multivariate CUSUM (k 0.5) of ViSTR-GP's standardized one-step innovations instead of each frame's g_t (same residual model, so the same NLL and log-VOL); `tr-phase` is the phase-indexed residual model along the phase tracked from vision, tested frame by frame, `tr-phase-mewma`, `tr-phase-cusum` and `tr-phase-glr` (window 120 frames) accumulate its innovations, `cnn-phase-cusum` and `tr-clean-phase-cusum` are the same on the CNN's and the cleaned-mask TR's estimates. `tr3-gp` is the paper's MVGP test on the 3-term TR, `tr3-phase` and `tr3-phase-cusum` (vistr's default) the phase-indexed model on it, per frame and with the CUSUM; `tr3-phase-cusum-image` fuses `tr3-phase-cusum` with the image-space channel (the masks' Tucker coefficients against their phase-indexed nominal model, CUSUM with k = sqrt(K)/2), each channel calibrated at alpha/2.\n"
    );
    let _ = writeln!(
        md,
        "NLL and log-VOL are means over the holdout frames, in degree units (the paper's); the false-alarm rate is the share of the holdout runs' frames flagged ({} frames; camera-fault runs and the long stream not included), ARL0 their frames per false alarm; the long nominal stream ({} frames, an hour at 30 fps) gives its own rate, ARL0 and alarm episodes per hour (alarms more than 30 frames apart). Thresholds: the rule each method used; `bootstrap` is vistr's default (the false-alarm rate on new data at most alpha with 90 % confidence, and at least the leave-run-out quantile, docs/detector.md), beside the leave-run-out quantile it replaces.\n",
        d["holdout_frames"], d["long_stream_frames"]
    );
    let _ = writeln!(
        md,
        "| method | NLL | log-VOL | paper NLL | paper log-VOL | threshold (rule) | leave-run-out quantile | false-alarm rate | ARL0 (frames) | long stream: rate / ARL0 / episodes per hour | incl. clean attack-run frames |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for name in &order {
        let m = &r["methods"][name];
        let (paper_nll, paper_vol) = PAPER_METHODS
            .iter()
            .find(|p| p.0 == *name)
            .map_or(("-".to_string(), "-".to_string()), |p| (p.1.to_string(), p.2.to_string()));
        let long = &m["long_stream"];
        let long_cell = if long.is_null() {
            "-".to_string()
        } else {
            format!(
                "{} / {} / {}",
                rate(&long["false_alarm_rate"]),
                long["arl0_frames"].as_f64().map_or("-".into(), |x| format!("{x:.0}")),
                long["alarm_episodes_per_hour"].as_f64().map_or("-".into(), |x| format!("{x:.1}"))
            )
        };
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {paper_nll} | {paper_vol} | {} ({}) | {} | {} | {} | {long_cell} | {} |",
            num(&m["nll"]),
            num(&m["log_vol"]),
            num(&m["threshold"]),
            m["threshold_rule"].as_str().unwrap_or(""),
            num(&m["threshold_leave_one_out"]),
            rate(&m["false_alarm_rate"]),
            m["arl0_frames"].as_f64().map_or("-".into(), |x| format!("{x:.0}")),
            rate(&m["false_alarm_rate_all_clean_frames"])
        );
    }
    let _ = writeln!(md, "\n## Attacks\n");
    let _ = writeln!(
        md,
        "Alarm frequency after the onset, and over the attacked frames whose reported angles differ from `truth.csv` by more than on any clean frame (\"false data\"); compare both with the false-alarm rate above. \"Detected\" counts the runs with any alarm after the onset (which chance alone gives over hundreds of frames), then those whose first alarm after the onset falls inside a deviating segment (a false-data frame or one at most 30 frames after one). Delays are from the onset (censored at the attacked frames) and from the first false-data frame to the first alarm inside a deviating segment (censored at the false-data frames).\n"
    );
    let _ = writeln!(
        md,
        "| attack | severity | runs | method | detected (any / in deviation) | alarm freq. | on false data | delay from onset / from deviation (frames) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let first = &r["methods"]["vistr-gp"]["attacks"];
    for (g, group) in first.as_array().into_iter().flatten().enumerate() {
        for name in &order {
            let a = &r["methods"][name]["attacks"][g];
            let _ = writeln!(
                md,
                "| {} {} | {} | {} | {name} | {} / {} | {} | {} | {} / {} |",
                group["type"].as_str().unwrap_or(""),
                group["profile"].as_str().unwrap_or(""),
                group["severity_cm"].as_f64().map_or("-".into(), |s| format!("{s} cm")),
                group["runs"],
                a["detected_runs"],
                a["detected_in_deviation_runs"],
                rate(&a["alarm_frequency"]),
                rate(&a["false_data_alarm_frequency"]),
                delay(&a["detection_delay_frames"]),
                delay(&a["deviation_delay_frames"])
            );
        }
    }
    summary_table(&mut md, r, &order);
    floor_table(&mut md, r, &order);
    camera_table(&mut md, r, &["tr3-phase-cusum", "vistr-gp"]);
    done_criteria(&mut md, r, "tr3-phase-cusum");
    let c = &r["cnn_settings"];
    let _ = writeln!(
        md,
        "\nCNN training: masks downsampled by {} (block average), frame stride {}, batches of {}, Adam lr {}, at most {} epochs with patience {}; trained once on half the fit runs, its residual models fitted on the other half (a CNN refit differs from its fold models by more than its error, so cross-fitted residuals would not describe it).\n",
        c["downsample"], c["frame_stride"], c["batch_size"], c["learning_rate"], c["max_epochs"], c["patience"]
    );
    let _ = writeln!(md, "## Timings (s, 2 cores)\n");
    for (k, v) in r["timings_s"].as_object().into_iter().flatten() {
        let _ = writeln!(md, "- {k}: {}", v.as_f64().map_or("-".into(), |x| format!("{x:.1}")));
    }
    md
}

/// Each camera-fault run (nominal motion, or a replay while the camera is
/// blinded): how much of the fault the camera checks flagged and how soon,
/// the alarms raised on fault frames that were still tested (false alarms on
/// a nominal run), the rest of the run's alarms, and the camera's status.
fn camera_faults(eval_runs: &[&Run], tallies: &[&RunTally]) -> Vec<Value> {
    eval_runs
        .iter()
        .zip(tallies)
        .filter(|(r, _)| matches!(RunClass::of(r), RunClass::Fault | RunClass::BlindedAttack))
        .filter_map(|(r, t)| {
            let f = t.fault.as_ref()?;
            Some(json!({
                "run": r.id(), "fault": f.kind, "attack": RunClass::of(r) == RunClass::BlindedAttack,
                "fault_frames": f.flagged.0, "flagged_share": f.flagged_share(), "flag_delay_frames": f.flag_delay(),
                "fault_frames_tested": f.on_fault.0, "fault_frame_alarms": f.on_fault.1,
                "elsewhere_tested": f.elsewhere.0, "elsewhere_alarms": f.elsewhere.1,
                "false_data_frames_tested": t.deviating.0, "false_data_alarms": t.deviating.1,
                "vision_lost_frames": t.camera.vision_lost.0, "vision_lost_times": t.camera.vision_lost.1,
                "camera_status": t.camera.status(),
            }))
        })
        .collect()
}

/// The camera-fault runs under `methods`: flagged, and with what alarms.
fn camera_table(md: &mut String, r: &Value, methods: &[&str]) {
    for name in methods {
        let Some(runs) = r["methods"][*name]["camera_faults"].as_array().filter(|a| !a.is_empty()) else {
            continue;
        };
        let _ = writeln!(
            md,
            "\n## Camera faults: {name}\n\nNominal motion with a camera fault (and replays with the camera blinded): the share of the fault's frames the camera checks flagged (not tested) and the frames to the first flag, alarms on the fault frames still tested (false alarms on nominal motion) and on the run's other tested frames, on false data for the blinded replays, and what the detector reported about its camera.\n"
        );
        let _ = writeln!(
            md,
            "| run | fault | flagged | flag delay | alarms on fault frames | other alarms | false-data alarms | camera status |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        for f in runs {
            let pair = |a: &str, b: &str| format!("{} / {}", f[a], f[b]);
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                f["run"].as_str().unwrap_or(""),
                f["fault"].as_str().unwrap_or(""),
                rate(&f["flagged_share"]),
                delay(&f["flag_delay_frames"]),
                pair("fault_frame_alarms", "fault_frames_tested"),
                pair("elsewhere_alarms", "elsewhere_tested"),
                if f["attack"] == true { pair("false_data_alarms", "false_data_frames_tested") } else { "-".into() },
                f["camera_status"].as_str().unwrap_or("")
            );
        }
    }
}

/// Every method by attack group: alarm frequency on false data, delay from
/// the deviation, runs detected in deviation.
fn summary_table(md: &mut String, r: &Value, order: &[&str]) {
    let groups = r["methods"]["vistr-gp"]["attacks"].as_array().cloned().unwrap_or_default();
    let label = |g: &Value| {
        let severity = g["severity_cm"].as_f64().map_or(String::new(), |s| format!(" {s} cm"));
        format!("{} {}{severity}", g["type"].as_str().unwrap_or(""), g["profile"].as_str().unwrap_or(""))
    };
    let _ = writeln!(
        md,
        "\n### Every method by attack: alarm frequency on false data / delay from the deviation (frames) / runs detected in deviation\n"
    );
    let _ =
        writeln!(md, "| method | false-alarm rate | {} |", groups.iter().map(label).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(groups.len()));
    for name in order {
        let m = &r["methods"][name];
        let cells: Vec<String> = (0..groups.len())
            .map(|g| {
                let a = &m["attacks"][g];
                format!(
                    "{} / {} / {}/{}",
                    rate(&a["false_data_alarm_frequency"]),
                    delay(&a["deviation_delay_frames"]),
                    a["detected_in_deviation_runs"],
                    a["runs"]
                )
            })
            .collect();
        let _ = writeln!(md, "| {name} | {} | {} |", rate(&m["false_alarm_rate"]), cells.join(" | "));
    }
}

/// The smallest constant replay each method detects in every run (an
/// alarm inside the deviation; an earlier alarm after the onset does not
/// disqualify it, the attacks table lists those) at a lift of at least
/// [`FLOOR_LIFT`] over its holdout false-alarm rate, this and every larger
/// severity.
pub fn detection_floor(m: &Value, holdout_frames: f64) -> (Option<f64>, Vec<(f64, bool, f64)>) {
    // A rate of zero is at most one alarm in the holdout frames.
    let far = m["false_alarm_rate"].as_f64().unwrap_or(f64::NAN).max(1.0 / holdout_frames.max(1.0));
    let mut cells: Vec<(f64, bool, f64)> = m["attacks"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|a| a["type"] == "replay" && a["profile"] == "constant")
        .filter_map(|a| {
            let severity = a["severity_cm"].as_f64()?;
            let every = a["alarmed_in_deviation_runs"] == a["runs"];
            let lift = a["false_data_alarm_frequency"].as_f64().unwrap_or(0.0) / far;
            Some((severity, every && lift >= FLOOR_LIFT, lift))
        })
        .collect();
    cells.sort_by(|a, b| a.0.total_cmp(&b.0));
    let floor = (0..cells.len()).find(|&i| cells[i..].iter().all(|c| c.1)).map(|i| cells[i].0);
    (floor, cells)
}

/// The lift over the false-alarm rate a detection must reach to count for the floor.
pub const FLOOR_LIFT: f64 = 20.0;

/// Per method, [`detection_floor`] and each severity's lift.
fn floor_table(md: &mut String, r: &Value, order: &[&str]) {
    let holdout_frames = r["dataset"]["holdout_frames"].as_f64().unwrap_or(0.0);
    let severities: Vec<f64> = detection_floor(&r["methods"][order[0]], holdout_frames).1.iter().map(|c| c.0).collect();
    let _ = writeln!(
        md,
        "\n### The detection floor: the smallest constant replay detected in every run (an alarm inside the deviation, whether or not an earlier one came after the onset) at a lift of at least {FLOOR_LIFT}x the holdout false-alarm rate, this and every larger severity\n"
    );
    let _ = writeln!(
        md,
        "| method | floor | {} |",
        severities.iter().map(|s| format!("{s} cm: every run? / lift")).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(severities.len()));
    for name in order {
        let (floor, cells) = detection_floor(&r["methods"][name], holdout_frames);
        let cells: Vec<String> =
            cells.iter().map(|(_, ok, lift)| format!("{} / {lift:.0}", if *ok { "yes" } else { "no" })).collect();
        let _ = writeln!(
            md,
            "| {name} | {} | {} |",
            floor.map_or("none".to_string(), |f| format!("{f} cm")),
            cells.join(" | ")
        );
    }
}

/// Issue 9's targets for `method`, each with its measured figure.
fn done_criteria(md: &mut String, r: &Value, method: &str) {
    let m = &r["methods"][method];
    let Some(attacks) = m["attacks"].as_array() else { return };
    let cycle = r["dataset"]["cycle_length"].as_f64().unwrap_or(f64::INFINITY);
    let alpha = r["alpha"].as_f64().unwrap_or(0.0);
    let mark = |ok: bool| if ok { "met" } else { "**missed**" };
    let _ = writeln!(md, "\n### Targets (issue 9) for `{method}`\n");
    let _ = writeln!(md, "| target | measured | |\n|---|---|---|");
    let far = m["false_alarm_rate"].as_f64().unwrap_or(f64::NAN);
    let _ = writeln!(md, "| holdout false-alarm rate <= alpha = {alpha} | {far:.4} | {} |", mark(far <= alpha));
    if let Some(long) = m["long_stream"]["false_alarm_rate"].as_f64() {
        let _ = writeln!(
            md,
            "| long stream's false-alarm rate <= 1.5 alpha (issue 16) | {long:.4} | {} |",
            mark(long <= 1.5 * alpha)
        );
    }
    let replay = |severity: f64| {
        attacks.iter().find(|a| {
            a["type"] == "replay" && a["profile"] == "constant" && a["severity_cm"].as_f64() == Some(severity)
        })
    };
    if let Some(a) = replay(0.1) {
        let (detected, runs) = (&a["alarmed_in_deviation_runs"], &a["runs"]);
        let _ = writeln!(
            md,
            "| replay constant 0.1 cm: an alarm inside the deviation in every run (issue 16) | {detected}/{runs} | {} |",
            mark(detected == runs)
        );
    }
    if let Some(a) = replay(0.2) {
        let delay = a["deviation_delay_frames"].as_f64().unwrap_or(f64::INFINITY);
        let _ = writeln!(
            md,
            "| replay constant 0.2 cm: mean delay from the first false-data frame <= 15 frames (issue 16) | {delay:.1} | {} |",
            mark(delay <= 15.0)
        );
    }
    for a in attacks {
        let runs = a["runs"].as_u64().unwrap_or(0);
        let detected = a["detected_in_deviation_runs"].as_u64().unwrap_or(0);
        let name = format!(
            "{} {}{}",
            a["type"].as_str().unwrap_or(""),
            a["profile"].as_str().unwrap_or(""),
            a["severity_cm"].as_f64().map_or(String::new(), |s| format!(" {s} cm"))
        );
        let early = a["alarmed_before_deviation_runs"].as_u64().unwrap_or(0);
        let deg = |v: &Value| v.as_f64().map_or("-".into(), |x| format!("{x:.4}"));
        let describe = |e: &Value| {
            let size =
                e["false_data_mean_deg"].as_f64().map_or(String::new(), |d| format!(", mean false data {d:.4}°"));
            format!("{} frames, chance {}{size}", e["frames"], num(&e["chance"]))
        };
        let alarms: Vec<String> =
            a["early_alarms"].as_array().map(|v| v.iter().map(describe).collect()).unwrap_or_default();
        let early_note = if early > 0 {
            let dataset = &r["dataset"];
            format!(
                " ({early} more alarmed after the onset, before the deviation passed the false-data limit of {}°; mean on clean frames {}°: {})",
                deg(&dataset["false_data_limit_deg"]),
                deg(&dataset["clean_false_data_mean_deg"]),
                alarms.join("; ")
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            md,
            "| {name}: every run detected in deviation | {detected}/{runs}{early_note} | {} |",
            mark(detected == runs)
        );
        let delay = a["deviation_delay_frames"].as_f64().unwrap_or(f64::INFINITY);
        let replay = a["type"] == "replay" && a["profile"] == "constant";
        let limit = match a["severity_cm"].as_f64() {
            Some(s) if replay && s >= 1.0 => Some((30.0, "30 frames")),
            Some(_) if replay => Some((cycle, "one cycle")),
            _ => None,
        };
        if let Some((limit, what)) = limit {
            let _ = writeln!(
                md,
                "| {name}: mean delay from the deviation <= {what} | {delay:.1} | {} |",
                mark(delay <= limit)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::{chance_within, detection_floor};

    fn replay(severity: f64, alarmed: u64, false_data_rate: f64) -> serde_json::Value {
        json!({"type": "replay", "profile": "constant", "severity_cm": severity, "runs": 3,
               "alarmed_in_deviation_runs": alarmed, "false_data_alarm_frequency": false_data_rate})
    }

    #[test]
    fn the_floor_is_the_smallest_severity_from_which_every_run_alarms_in_the_deviation_at_lift_20() {
        // False-alarm rate 0.001: a lift of 20 needs 0.02 on the false data.
        let m = json!({"false_alarm_rate": 0.001, "attacks": [
            replay(0.5, 3, 0.9), replay(0.1, 2, 0.9), replay(0.2, 3, 0.05), replay(1.0, 3, 0.95),
        ]});
        let (floor, cells) = detection_floor(&m, 10_000.0);
        assert_eq!(floor, Some(0.2));
        assert_eq!(
            cells.iter().map(|c| (c.0, c.1)).collect::<Vec<_>>(),
            [(0.1, false), (0.2, true), (0.5, true), (1.0, true)]
        );
        assert!((cells[2].2 - 900.0).abs() < 1e-9);
        // A larger severity below the lift breaks the floor beneath it.
        let m = json!({"false_alarm_rate": 0.001, "attacks": [replay(0.2, 3, 0.9), replay(0.5, 3, 0.01)]});
        assert_eq!(detection_floor(&m, 10_000.0).0, None);
        // No holdout false alarm: the rate is taken as one alarm in the holdout frames.
        let m = json!({"false_alarm_rate": 0.0, "attacks": [replay(0.2, 3, 0.001)]});
        assert_eq!(detection_floor(&m, 10_000.0).0, None);
        assert_eq!(detection_floor(&m, 100_000.0).0, Some(0.2));
    }

    #[test]
    fn the_chance_counts_windows_that_hold_an_alarm() {
        let alarms = vec![vec![false, false, true, false, false, false]];
        // Windows of 2: [0,1] [1,2] [2,3] [3,4] [4,5]; two hold the alarm.
        assert!((chance_within(&alarms, 2) - 0.4).abs() < 1e-12);
        assert!((chance_within(&alarms, 6) - 1.0).abs() < 1e-12);
        assert!(chance_within(&[vec![false; 4]], 1).abs() < 1e-12);
        assert!(chance_within(&[vec![true; 2]], 3).is_nan());
    }
}
