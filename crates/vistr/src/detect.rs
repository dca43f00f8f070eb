//! `vistr detect`: stream runs through a fitted detector, one CSV row per frame.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use indicatif::ProgressBar;
use rayon::prelude::*;
use tempfile::NamedTempFile;
use vistr_data::{CacheLocation, Dataset, Run, RunKind};
use vistr_detect::{Detector, FrameInput};
use vistr_eval::{RunTally, arl0_frames, attack_summaries, false_alarm_rate, metrics};
use vistr_live::{ReportColumns, RowOrigin};

use crate::fit::{bar, open_dataset};

/// Runs the command.
pub fn run(model: &Path, data: &Path, run_ids: &[String], out: &Path, cache: CacheLocation) -> Result<()> {
    let to_stdout = out == Path::new("-");
    if out.is_dir() {
        bail!("--out {} is a folder; give a file name ending in .csv, or - for standard output", out.display());
    }
    let detector = Detector::load(model)?;
    let dataset = open_dataset(data, cache)?;
    check_compatible(&detector, &dataset, data)?;
    let runs = select_runs(&detector, &dataset, run_ids, data)?;
    let deviation_deg = metrics::false_data_limit_deg(&runs);
    // Each run's rows go to a part file of their own as they are computed (runs
    // stream in parallel), then the parts are joined in run order into a
    // temporary file renamed at the end: nothing is held in memory, and an
    // interrupted run leaves no half-written CSV.
    let folder = if to_stdout { std::env::temp_dir() } else { folder_of(out).to_path_buf() };

    let frames: usize = runs.iter().map(|r| r.len()).sum();
    let progress = bar(frames as u64, "detecting");
    let results = runs
        .par_iter()
        .map(|run| stream_run(&detector, run, deviation_deg, &folder, &progress))
        .collect::<Result<Vec<_>>>()?;
    progress.finish_and_clear();

    let parts: Vec<&NamedTempFile> = results.iter().map(|(part, _)| part).collect();
    if to_stdout {
        join_parts(&detector, &parts, std::io::stdout().lock()).context("standard output")?;
    } else {
        let mut file = tempfile::Builder::new()
            .prefix(".vistr-")
            .suffix(".csv.tmp")
            .tempfile_in(&folder)
            .with_context(|| format!("cannot write in {}", folder.display()))?;
        join_parts(&detector, &parts, file.as_file_mut()).with_context(|| file.path().display().to_string())?;
        file.as_file().sync_data().with_context(|| file.path().display().to_string())?;
        file.persist(out).map_err(|e| e.error).with_context(|| out.display().to_string())?;
    }
    let tallies: Vec<&RunTally> = results.iter().map(|(_, t)| t).collect();
    // With the CSV on standard output, the summary goes to standard error.
    let summary = summary(&runs, &tallies, &detector, deviation_deg);
    if to_stdout {
        eprint!("{summary}");
    } else {
        print!("{summary}");
        println!("wrote {} ({frames} frames)", out.display());
    }
    Ok(())
}

/// The folder a file is written in (`.` for a bare file name).
fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The header, then each run's rows in order.
fn join_parts(detector: &Detector, parts: &[&NamedTempFile], out: impl Write) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(out);
    {
        let mut header = csv::Writer::from_writer(&mut out);
        header.write_record(ReportColumns::of(detector, false).header())?;
        header.flush()?;
    }
    for part in parts {
        let mut rows = std::fs::File::open(part.path())?;
        std::io::copy(&mut rows, &mut out)?;
    }
    out.flush()
}

fn check_compatible(detector: &Detector, dataset: &Dataset, data: &Path) -> Result<()> {
    let (model, info) = (detector.info(), dataset.info());
    let manifest = data.join("dataset.json");
    if model.joints != info.joints {
        bail!(
            "{}: joints [{}] differ from the model's [{}]",
            manifest.display(),
            info.joints.join(", "),
            model.joints.join(", ")
        );
    }
    if (model.height, model.width) != (info.height, info.width) {
        bail!(
            "{}: masks are {} x {}, the model was fitted on {} x {}",
            manifest.display(),
            info.height,
            info.width,
            model.height,
            model.width
        );
    }
    // Other ids pick other pixels as the robot: the model's estimator would see other masks.
    if model.object_ids != info.object_ids {
        let ids = |ids: &Option<vistr_data::ObjectIds>| {
            ids.as_ref().map_or("none (every non-zero pixel is the robot)".to_string(), |ids| format!("[{ids}]"))
        };
        bail!(
            "{}: field `object_ids`: the masks' robot labels are {}, the model was fitted on {}: refit on masks \
             labelled the same way",
            manifest.display(),
            ids(&info.object_ids),
            ids(&model.object_ids)
        );
    }
    Ok(())
}

/// The runs asked for, or every run the model was not fitted on.
fn select_runs<'a>(detector: &Detector, dataset: &'a Dataset, run_ids: &[String], data: &Path) -> Result<Vec<&'a Run>> {
    if run_ids.is_empty() {
        let fitted = &detector.parts().summary.fit_runs;
        let runs: Vec<&Run> = dataset.runs().iter().filter(|r| !fitted.iter().any(|f| f == r.id())).collect();
        if runs.is_empty() {
            bail!("{}: every run was used for fitting; name runs with --run", data.display());
        }
        return Ok(runs);
    }
    run_ids
        .iter()
        .map(|id| {
            let manifest = data.join("dataset.json");
            dataset.run(id).ok_or_else(|| anyhow!("--run {id}: no such run in {}", manifest.display()))
        })
        .collect()
}

/// Streams one run, writing its rows (without the header) to a part file in `folder`.
fn stream_run(
    detector: &Detector,
    run: &Run,
    deviation_deg: Option<f64>,
    folder: &Path,
    progress: &ProgressBar,
) -> Result<(NamedTempFile, RunTally)> {
    let part = tempfile::Builder::new()
        .prefix(".vistr-part-")
        .tempfile_in(folder)
        .with_context(|| format!("cannot write in {}", folder.display()))?;
    let written = || part.path().display().to_string();
    let columns = ReportColumns::of(detector, false);
    let mut rows = csv::Writer::from_writer(std::io::BufWriter::new(part.reopen().with_context(written)?));
    let mut tally = RunTally::of_run(run);
    let mut stream = detector.stream();
    let mut record: Vec<String> = Vec::new();
    for (k, mask) in run.masks().enumerate() {
        let mask = mask?;
        let time_s = run.times()[k];
        let report = stream.push(FrameInput { mask: &mask, reported: run.reported().frame(k), time_s });
        let deviating = metrics::is_false_data(run, k, deviation_deg);
        tally.add(k as u64, &report, deviating);
        columns.record(RowOrigin { cell: None, run: run.id(), frame: k as u64, time_s }, &report, &mut record);
        rows.write_record(&record).with_context(written)?;
        progress.inc(1);
    }
    rows.flush().with_context(written)?;
    Ok((part, tally))
}

/// The runs with a camera fault: how much of it was flagged, how soon, and the attack alarms
/// on its frames and elsewhere.
fn faults_table(tallies: &[&RunTally], s: &mut String) {
    let faults: Vec<(&RunTally, &metrics::FaultTally)> =
        tallies.iter().filter_map(|t| t.fault.as_ref().map(|f| (*t, f))).collect();
    if faults.is_empty() {
        return;
    }
    let rate =
        |(n, k): (u64, u64)| if n == 0 { format!("{k}/{n}") } else { format!("{k}/{n} ({:.4})", k as f64 / n as f64) };
    let _ = writeln!(
        s,
        "camera faults: fault frames flagged with a camera reason, delay from the onset to the first flag, attack alarms on tested fault frames and on the run's other tested frames"
    );
    let _ = writeln!(
        s,
        "{:<22} {:<15} {:>7} {:>8} {:>7} {:>20} {:>20}",
        "run", "fault", "frames", "flagged", "delay", "alarms on fault", "alarms elsewhere"
    );
    for (t, f) in faults {
        let _ = writeln!(
            s,
            "{:<22} {:<15} {:>7} {:>8} {:>7} {:>20} {:>20}",
            t.run,
            f.kind,
            f.flagged.0,
            f.flagged_share().map_or("-".into(), |x| format!("{x:.3}")),
            f.flag_delay().map_or("-".into(), |d| d.to_string()),
            rate(f.on_fault),
            rate(f.elsewhere)
        );
    }
}

fn summary(runs: &[&Run], tallies: &[&RunTally], detector: &Detector, deviation_deg: Option<f64>) -> String {
    let mut s = String::new();
    let rate = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.4}"));
    let _ = writeln!(
        s,
        "threshold {} > {:.3} ({})",
        crate::inspect::tested_name(detector.parts().accumulation),
        detector.threshold().value,
        detector.threshold().rule.name()
    );
    let _ = writeln!(
        s,
        "{:<22} {:>7} {:>8} {:>12} {:>13} {:>11} {:>7} {:>7}  camera",
        "run", "frames", "degraded", "clean alarms", "attack alarms", "first alarm", "onset", "delay"
    );
    for (run, t) in runs.iter().zip(tallies) {
        let opt = |v: Option<u64>| v.map_or("-".to_string(), |x| x.to_string());
        let _ = writeln!(
            s,
            "{:<22} {:>7} {:>8} {:>12} {:>13} {:>11} {:>7} {:>7}  {}",
            run.id(),
            t.frames,
            t.degraded,
            format!("{}/{}", t.clean.1, t.clean.0),
            if t.onset.is_some() { format!("{}/{}", t.attacked.1, t.attacked.0) } else { "-".into() },
            opt(t.first_alarm),
            opt(t.onset),
            if t.onset.is_some() { t.delay().map_or("missed".into(), |d| d.to_string()) } else { "-".into() },
            t.camera.status()
        );
    }
    // Runs with a camera fault are not clean nominal data, whatever their split.
    let nominal: Vec<&RunTally> = runs
        .iter()
        .zip(tallies)
        .filter(|(r, t)| matches!(r.info().kind, RunKind::Nominal { .. }) && t.fault.is_none())
        .map(|(_, t)| *t)
        .collect();
    let _ = writeln!(
        s,
        "false-alarm rate: {} on the nominal runs without a camera fault (ARL0 {} frames), {} on every clean frame (nominal runs and attack runs before onset)",
        rate(false_alarm_rate(nominal.iter().copied())),
        arl0_frames(nominal.iter().copied()).map_or("-".into(), |a| format!("{a:.0}")),
        rate(false_alarm_rate(tallies.iter().copied()))
    );
    faults_table(tallies, &mut s);
    let summaries = attack_summaries(runs, tallies);
    if summaries.is_empty() {
        return s;
    }
    if let Some(limit) = deviation_deg {
        let _ = writeln!(
            s,
            "frames with false data: attacked frames whose reported angles differ from truth.csv by more than {limit:.4} deg (the most on any clean frame)"
        );
    }
    let _ = writeln!(
        s,
        "detected: any alarm after the onset / first alarm after the onset inside a deviating segment (false data, or at most {} frames after); delays: from the onset / from the first false-data frame (censored)",
        vistr_eval::metrics::DEVIATION_GAP_FRAMES
    );
    let _ = writeln!(
        s,
        "{:<22} {:>8} {:>5} {:>9} {:>15} {:>16} {:>15}",
        "attack", "severity", "runs", "detected", "alarm freq", "freq false data", "delay (mean)"
    );
    let delay = |d: Option<f64>| d.map_or("-".into(), |d| format!("{d:.1}"));
    for a in &summaries {
        let _ = writeln!(
            s,
            "{:<22} {:>8} {:>5} {:>9} {:>15} {:>16} {:>15}",
            format!("{} {}", a.kind, a.profile),
            a.severity_cm.map_or("-".into(), |c| format!("{c} cm")),
            a.runs,
            format!("{} / {}", a.detected_runs, a.detected_in_deviation_runs),
            rate(a.alarm_frequency),
            format!("{} ({})", rate(a.deviating_alarm_frequency), a.deviating_frames),
            format!("{} / {}", delay(a.detection_delay_frames), delay(a.deviation_delay_frames))
        );
    }
    s
}
