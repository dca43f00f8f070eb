//! `cargo xtask bench`: the criterion suite on 2 threads, the end-to-end
//! figures users care about, the live figures of `vistr watch` through a
//! broker ([`live`]), `bench.json`, and the comparison with a baseline (see
//! `docs/performance.md`).

mod figures;
#[cfg(feature = "kafka")]
mod fleet;
mod live;
mod probe;
mod reference;
mod scaling;

/// The prefix of the fleet figures' names (measured when xtask is built with `kafka`).
const FLEET_PREFIX: &str = "fleet/";

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Instant, SystemTime};

use anyhow::{Context, Result, anyhow, bail, ensure};
use serde_json::Value;

pub use figures::{BenchFile, Figure, compare};
pub use probe::fit_probe;
pub use scaling::run as scaling;

/// What `cargo xtask bench` was asked for.
pub struct BenchOptions {
    /// Criterion's quick mode, the small preset for the end-to-end fit, no evaluation run.
    pub quick: bool,
    /// Where to write `bench.json`.
    pub save: Option<PathBuf>,
    /// A baseline `bench.json` to compare with.
    pub compare: Option<PathBuf>,
    /// A normalised figure worse than the baseline's by more than this fails.
    pub factor: f64,
    /// Only this package's criterion benchmarks, and no end-to-end figures.
    pub package: Option<String>,
    /// Extra arguments for criterion (a filter, for instance).
    pub criterion_args: Vec<String>,
    /// Only the live figures ([`live`]): no criterion, no end-to-end figures. Without it,
    /// the full suite (not `--quick`, not `--package`) measures them last.
    pub live: bool,
}

/// The packages with criterion benchmarks.
const PACKAGES: [&str; 6] = ["vistr-data", "vistr-sim", "vistr-tr", "vistr-gp", "vistr-cnn", "vistr-detect"];

/// How many times a figure over the allowance is measured again before the
/// comparison fails. A slowdown in the code is there in every measurement;
/// a noisy neighbour on a shared CI machine seldom is (2026-12-17: one quick
/// figure at 2.02x on CI, 1.39x on the machine of record).
const CONFIRMATIONS: usize = 2;

/// Runs the suite; `Ok(false)` when the comparison found a regression.
pub fn run(options: &BenchOptions, root: &Path) -> Result<bool> {
    ensure!(
        options.factor > 1.0 && options.factor.is_finite(),
        "--factor {}: must be a number above 1",
        options.factor
    );
    // Read the baseline first: a bad file should fail before a long run.
    let baseline = options.compare.as_deref().map(BenchFile::load).transpose()?;
    ensure!(
        !(options.live && (options.quick || options.package.is_some())),
        "--live runs alone: no --quick, no --package"
    );
    let (reference_s, figures) = measure(options, root, None)?;
    ensure!(!figures.is_empty(), "the benchmarks ran but no criterion results were found");
    let mut file = BenchFile { quick: options.quick, reference_s, figures };
    println!("\n| figure | median | unit | normalised |\n|---|---|---|---|");
    for f in &file.figures {
        println!("| {} | {:.4} | {} | {:.4e} |", f.name, f.median, f.unit, f.normalised);
    }
    let mut comparison = baseline.as_ref().map(|b| compare(&file, b, options.factor));
    for attempt in 1..=CONFIRMATIONS {
        let Some(found) = comparison.as_ref().filter(|c| !c.regressions.is_empty()) else { break };
        let names: Vec<String> = found.regressions.iter().map(|(name, _)| name.clone()).collect();
        eprintln!("measuring again ({attempt} of {CONFIRMATIONS}) what is over the allowance: {}", names.join(", "));
        let (_, again) = measure(options, root, Some(&names))?;
        keep_the_faster(&mut file.figures, again);
        comparison = baseline.as_ref().map(|b| compare(&file, b, options.factor));
    }
    if let Some(path) = &options.save {
        file.save(path)?;
        println!("wrote {}", path.display());
    }
    let Some(comparison) = comparison else { return Ok(true) };
    println!(
        "\nagainst {} (fails above {}x; a figure over it is measured up to {CONFIRMATIONS} more times, the fastest kept):\n\n{}",
        options.compare.as_ref().unwrap().display(),
        options.factor,
        comparison.table
    );
    if comparison.regressions.is_empty() {
        println!("no figure is worse than {}x the baseline", options.factor);
        return Ok(true);
    }
    for (name, ratio) in &comparison.regressions {
        eprintln!("regression: {name} is {ratio:.2}x the baseline (normalised) in every measurement");
    }
    Ok(false)
}

/// Replaces each figure by its new measurement where that one is faster
/// (lower normalised value; higher for [`figures::HIGHER_IS_BETTER`]): the
/// fastest of repeated runs is the one least disturbed by the rest of the machine.
fn keep_the_faster(figures: &mut [Figure], again: Vec<Figure>) {
    for new in again {
        if let Some(old) = figures.iter_mut().find(|f| f.name == new.name)
            && new.worse_than(old) < 1.0
        {
            *old = new;
        }
    }
}

/// One measurement of the suite, or of the named figures only: the reference
/// workload's time (mean of before and after) and the normalised figures.
fn measure(options: &BenchOptions, root: &Path, only: Option<&[String]>) -> Result<(f64, Vec<Figure>)> {
    let started = SystemTime::now();
    let reference_before = reference::measure();
    eprintln!("reference workload: {:.2} ms", reference_before * 1e3);
    let criterion_names: Option<Vec<&String>> = only.map(|names| {
        names
            .iter()
            .filter(|n| !n.starts_with(END_TO_END) && !n.starts_with(live::PREFIX) && !n.starts_with(FLEET_PREFIX))
            .collect()
    });
    if !options.live && criterion_names.as_ref().is_none_or(|names| !names.is_empty()) {
        run_criterion(options, criterion_names.as_deref())?;
    }
    let mut end_to_end = Vec::new();
    let end_to_end_wanted = only.is_none_or(|names| names.iter().any(|n| n.starts_with(END_TO_END)));
    if !options.live && options.package.is_none() && end_to_end_wanted {
        end_to_end = end_to_end_figures(options.quick, root)?;
    }
    // Last, with the machine to themselves; never in the quick suite (CI).
    let mut live_figures = Vec::new();
    let live_wanted = only.is_none_or(|names| names.iter().any(|n| n.starts_with(live::PREFIX)));
    let fleet_wanted = only.is_none_or(|names| names.iter().any(|n| n.starts_with(FLEET_PREFIX)));
    if (options.live || (!options.quick && options.package.is_none())) && (live_wanted || fleet_wanted) {
        live_figures = live::figures(live_wanted, fleet_wanted)?;
    }
    let reference_after = reference::measure();
    eprintln!("reference workload after the suite: {:.2} ms", reference_after * 1e3);
    let reference_s = 0.5 * (reference_before + reference_after);

    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root.join("target"), PathBuf::from);
    let mut figures =
        if options.live { Vec::new() } else { criterion_figures(&target.join("criterion"), started, reference_s)? };
    for (name, value, unit) in end_to_end {
        figures.push(if unit == "bytes" {
            Figure::as_measured(name, value, &unit)
        } else {
            Figure::time(name, value, &unit, 1.0, reference_s)
        });
    }
    figures.extend(live_figures);
    if let Some(names) = only {
        figures.retain(|f| names.contains(&f.name));
    }
    Ok((reference_s, figures))
}

/// The prefix of the figures measured outside criterion.
const END_TO_END: &str = "end_to_end/";

/// `cargo bench` on 2 threads; with `only`, just the benchmarks of those ids.
fn run_criterion(options: &BenchOptions, only: Option<&[&String]>) -> Result<()> {
    let mut command = Command::new(env!("CARGO"));
    // xtask is selected too (it has no benchmarks) so that cargo unifies the
    // dependencies' features with xtask's own release build and reuses it:
    // without it, syn, clap and serde differ and the whole tree is rebuilt.
    command.args(["bench", "-p", "xtask"]);
    match &options.package {
        Some(package) => command.args(["-p", package]),
        None => command.args(PACKAGES.iter().flat_map(|p| ["-p", p])),
    };
    command.args(["--bench", "*", "--"]);
    if options.quick {
        command.arg("--quick");
    }
    match only {
        // Criterion takes one filter, a regular expression on the full id.
        Some(names) => {
            command.arg(exact_ids(names));
        }
        None => {
            command.args(&options.criterion_args);
        }
    }
    // The benchmark machine of record has 2 cores; measure on 2 threads everywhere.
    command.env("RAYON_NUM_THREADS", "2");
    let status = command.status().context("cannot run cargo bench")?;
    ensure!(status.success(), "cargo bench failed ({status})");
    Ok(())
}

/// A regular expression matching exactly these benchmark ids.
fn exact_ids(names: &[&String]) -> String {
    let escaped: Vec<String> = names
        .iter()
        .map(|name| {
            name.chars()
                .flat_map(|c| {
                    let special = "\\.+*?()|[]{}^$".contains(c);
                    special.then_some('\\').into_iter().chain([c])
                })
                .collect()
        })
        .collect();
    format!("^({})$", escaped.join("|"))
}

/// The fit at the preset's scale (wall time and peak memory of a separate
/// process) and, for the full suite, the evaluation's wall time.
fn end_to_end_figures(quick: bool, root: &Path) -> Result<Vec<(String, f64, String)>> {
    let (preset, data) = if quick {
        ("small", crate::eval::simulated(vistr_sim::Preset::Small, 0)?)
    } else {
        ("paper", crate::eval::simulated(vistr_sim::Preset::Paper, 0)?)
    };
    let exe = std::env::current_exe().context("cannot find the xtask binary")?;
    eprintln!("end to end: vistr fit (TR + MVGP) on the {preset} preset");
    let output = Command::new(&exe)
        .args(["bench-probe-fit", "--data"])
        .arg(&data)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .context("cannot run the fit probe")?;
    if !output.status.success() {
        bail!("the fit probe failed: {}", String::from_utf8_lossy(&output.stderr));
    }
    let probe: Value = serde_json::from_slice(&output.stdout).context("the fit probe's output")?;
    let mut figures =
        vec![(format!("end_to_end/fit_{preset}/wall"), probe["fit_s"].as_f64().unwrap_or(f64::NAN), "s".into())];
    if let Some(peak) = probe["peak_rss_bytes"].as_f64() {
        figures.push((format!("end_to_end/fit_{preset}/peak_rss"), peak, "bytes".into()));
    }
    if !quick {
        eprintln!("end to end: cargo xtask eval (paper preset)");
        let started = Instant::now();
        let status = Command::new(&exe)
            .args(["eval", "--out"])
            .arg(root.join("target/bench-eval"))
            .env("RAYON_NUM_THREADS", "2")
            .status()
            .context("cannot run the evaluation")?;
        ensure!(status.success(), "the evaluation failed ({status})");
        figures.push(("end_to_end/eval_paper/wall".into(), started.elapsed().as_secs_f64(), "s".into()));
    }
    Ok(figures)
}

/// Every criterion result written since `since`: the median per iteration,
/// or per element where the benchmark declares a throughput.
fn criterion_figures(dir: &Path, since: SystemTime, reference_s: f64) -> Result<Vec<Figure>> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(folder) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&folder) else { continue };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.file_name().is_some_and(|n| n == "benchmark.json")
                && path.parent().is_some_and(|p| p.ends_with("new"))
            {
                let fresh = entry.metadata().and_then(|m| m.modified()).is_ok_and(|t| t >= since);
                if fresh {
                    found.push(path);
                }
            }
        }
    }
    found.sort();
    let read = |path: &Path| -> Result<Value> {
        let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
        serde_json::from_str(&text).with_context(|| path.display().to_string())
    };
    found
        .iter()
        .map(|path| {
            let benchmark = read(path)?;
            let estimates = read(&path.with_file_name("estimates.json"))?;
            let name = benchmark["full_id"].as_str().ok_or_else(|| anyhow!("{}: no full_id", path.display()))?;
            let median_ns = estimates["median"]["point_estimate"]
                .as_f64()
                .ok_or_else(|| anyhow!("{}: no median", path.with_file_name("estimates.json").display()))?;
            let elements = benchmark["throughput"]["Elements"].as_f64().filter(|&n| n > 0.0);
            Ok(match elements {
                Some(n) => Figure::time(name, median_ns * 1e-9 / n, "ns/element", 1e9, reference_s),
                None => Figure::time(name, median_ns * 1e-9, "ns/iter", 1e9, reference_s),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_filter_matches_exactly_the_named_ids() {
        let names = ["mvgp_fit/fit/N10_T300_J6".to_string(), "a.b+(c)".to_string()];
        let filter = exact_ids(&names.iter().collect::<Vec<_>>());
        assert_eq!(filter, r"^(mvgp_fit/fit/N10_T300_J6|a\.b\+\(c\))$");
    }

    #[test]
    fn a_second_measurement_replaces_a_figure_only_when_faster() {
        let figure =
            |name: &str, normalised| Figure { name: name.into(), median: normalised, unit: "s".into(), normalised };
        let mut figures = vec![figure("a", 2.0), figure("b", 1.0)];
        keep_the_faster(&mut figures, vec![figure("a", 1.5), figure("b", 1.2), figure("c", 0.1)]);
        assert_eq!(figures.iter().map(|f| f.normalised).collect::<Vec<_>>(), [1.5, 1.0]);
    }
}
