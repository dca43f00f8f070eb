//! The end-to-end fit, run as its own process so that its peak memory is
//! its own: what `vistr fit` does with the default method (TR + MVGP).

use std::path::Path;
use std::time::Instant;

use anyhow::{Result, anyhow};
use vistr_data::{CacheLocation, Dataset, OpenOptions};
use vistr_detect::{DetectorSettings, ModelInfo, TrainingRun};

/// Reads the fit runs of `data`, fits the default detector, and prints
/// `{"fit_s": ..., "peak_rss_bytes": ...}` (the peak is the process's
/// high-water mark, Linux only, else null).
pub fn fit_probe(data: &Path) -> Result<()> {
    let started = Instant::now();
    let dataset = Dataset::load(data, &OpenOptions { cache: CacheLocation::BesideDataset })
        .map_err(|errors| anyhow!("{}: {} problem(s), first: {}", data.display(), errors.len(), errors[0]))?;
    let runs = dataset.fit_runs().map(|run| TrainingRun::from_run(run, || {})).collect::<Result<Vec<_>, _>>()?;
    let info = dataset.info();
    let model_info = ModelInfo::of_dataset(info);
    DetectorSettings::default().fit(model_info, &runs, &|_, _, _| {})?;
    let fit_s = started.elapsed().as_secs_f64();
    println!("{}", serde_json::json!({ "fit_s": fit_s, "peak_rss_bytes": peak_rss_bytes() }));
    Ok(())
}

/// `VmHWM` of `/proc/self/status`, in bytes.
fn peak_rss_bytes() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}
