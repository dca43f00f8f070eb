//! `bench.json`: named figures, each normalised by a reference workload
//! timed in the same run, and the comparison of two such files.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use serde_json::{Value, json};

/// The schema tag of `bench.json`.
pub const SCHEMA: &str = "vistr-bench/1";

/// One measured figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// A stable name, e.g. `tr/predict/one_thread/480x640`.
    pub name: String,
    /// The median.
    pub median: f64,
    /// Its unit: `ns/iter`, `ns/frame`, `s`, `bytes`, ...
    pub unit: String,
    /// Times: `median / reference` (both in seconds); sizes and the live
    /// figures: the median itself ([`Figure::as_measured`]).
    pub normalised: f64,
}

impl Figure {
    /// A time figure, normalised by the reference workload's time.
    pub fn time(name: impl Into<String>, seconds: f64, unit: &str, scale: f64, reference_s: f64) -> Self {
        Self { name: name.into(), median: seconds * scale, unit: unit.into(), normalised: seconds / reference_s }
    }

    /// A figure kept as measured (its normalised value is the median itself): one that does
    /// not scale with a machine's speed as a CPU time does. A size (memory does not), and the
    /// live figures: a latency through a broker and a count of cells on 2 cores are
    /// properties of the whole loop (broker, network stack, scheduler), not of the CPU.
    pub fn as_measured(name: impl Into<String>, value: f64, unit: &str) -> Self {
        Self { name: name.into(), median: value, unit: unit.into(), normalised: value }
    }

    /// How many times worse than `baseline` this figure is, by the normalised values: above
    /// 1 is worse. Lower is better for every figure except the [`HIGHER_IS_BETTER`] ones (a
    /// count of cells sustained), whose ratio is inverted.
    pub fn worse_than(&self, baseline: &Self) -> f64 {
        if HIGHER_IS_BETTER.iter().any(|prefix| self.name.starts_with(prefix)) {
            baseline.normalised / self.normalised
        } else {
            self.normalised / baseline.normalised
        }
    }
}

/// Figures for which more is better: capacities, not costs.
pub const HIGHER_IS_BETTER: [&str; 2] = ["live/max_cells_", "fleet/max_cells_"];

/// A whole run of the suite.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchFile {
    /// Whether it was the quick suite.
    pub quick: bool,
    /// The reference workload's median time, seconds.
    pub reference_s: f64,
    /// Every figure.
    pub figures: Vec<Figure>,
}

impl BenchFile {
    /// As JSON (the `bench.json` schema).
    pub fn to_json(&self) -> Value {
        json!({
            "schema": SCHEMA,
            "quick": self.quick,
            "threads": 2,
            "cpus": std::thread::available_parallelism().map_or(0, |n| n.get()),
            "reference": {
                "name": super::reference::NAME,
                "median_s": self.reference_s,
                "what": super::reference::WHAT,
            },
            "figures": self.figures.iter().map(|f| json!({
                "name": f.name, "median": f.median, "unit": f.unit, "normalised": f.normalised,
            })).collect::<Vec<_>>(),
        })
    }

    /// Reads a `bench.json`.
    ///
    /// # Errors
    /// A missing or unreadable file, or one that is not of this schema; the
    /// message names the file and the field.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
        let value: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        Self::from_json(&value).with_context(|| path.display().to_string())
    }

    fn from_json(value: &Value) -> Result<Self> {
        if value["schema"] != SCHEMA {
            bail!("field schema: expected \"{SCHEMA}\", found {}", value["schema"]);
        }
        let number = |v: &Value, field: &str| v[field].as_f64().ok_or_else(|| anyhow!("field {field}: not a number"));
        let figures = value["figures"]
            .as_array()
            .ok_or_else(|| anyhow!("field figures: not an array"))?
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let name = f["name"].as_str().ok_or_else(|| anyhow!("figures[{k}].name: not a string"))?;
                let unit = f["unit"].as_str().ok_or_else(|| anyhow!("figures[{k}].unit: not a string"))?;
                let median = number(f, "median").with_context(|| format!("figures[{k}]"))?;
                let normalised = number(f, "normalised").with_context(|| format!("figures[{k}]"))?;
                Ok(Figure { name: name.into(), median, unit: unit.into(), normalised })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            quick: value["quick"].as_bool().unwrap_or(false),
            reference_s: number(&value["reference"], "median_s").context("reference")?,
            figures,
        })
    }

    /// Writes the file atomically (a temporary file, then a rename).
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(&self.to_json())?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, text + "\n").with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
    }
}

/// The comparison of a run against a baseline.
#[derive(Debug)]
pub struct Comparison {
    /// A Markdown table: every figure with both normalised values and the ratio.
    pub table: String,
    /// Figures worse than the factor allows: (name, ratio).
    pub regressions: Vec<(String, f64)>,
}

/// Figures whose run-to-run spread on the 2-core machine is itself near 2x,
/// and the extra factor they are allowed. CNN inference goes through
/// candle's own CPU thread pool: within one hour on an otherwise idle
/// machine, `cnn_predict/one_frame` measured 210–395 µs and 1.0–2.3x the
/// baseline's normalised value with no change to the CNN (2026-12-14).
const NOISY_FIGURES: [(&str, f64); 1] = [("cnn_predict/", 1.5)];

/// The factor a figure may exceed its baseline by.
fn allowed_factor(name: &str, factor: f64) -> f64 {
    NOISY_FIGURES.iter().find(|(prefix, _)| name.starts_with(prefix)).map_or(factor, |(_, extra)| factor * extra)
}

/// Compares `new` with `baseline`: a figure regresses when its normalised
/// value is worse than the baseline's by more than `factor` (more for the
/// `NOISY_FIGURES`; for the [`HIGHER_IS_BETTER`] ones, worse is below). Figures present in one file only are listed and do
/// not fail.
pub fn compare(new: &BenchFile, baseline: &BenchFile, factor: f64) -> Comparison {
    let mut table =
        String::from("| figure | baseline | now | unit | normalised ratio | |\n|---|---|---|---|---|---|\n");
    let mut regressions = Vec::new();
    for figure in &new.figures {
        let Some(old) = baseline.figures.iter().find(|f| f.name == figure.name) else {
            let _ = writeln!(table, "| {} | - | {:.4} | {} | new | |", figure.name, figure.median, figure.unit);
            continue;
        };
        let ratio = figure.worse_than(old);
        let verdict = if ratio > allowed_factor(&figure.name, factor) {
            regressions.push((figure.name.clone(), ratio));
            "**worse**"
        } else {
            ""
        };
        let _ = writeln!(
            table,
            "| {} | {:.4} | {:.4} | {} | {ratio:.2} | {verdict} |",
            figure.name, old.median, figure.median, figure.unit
        );
    }
    for old in baseline.figures.iter().filter(|o| !new.figures.iter().any(|f| f.name == o.name)) {
        let _ = writeln!(table, "| {} | {:.4} | - | {} | not measured | |", old.name, old.median, old.unit);
    }
    Comparison { table, regressions }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noisy_figures_get_a_wider_allowance_and_others_do_not() {
        assert!((allowed_factor("cnn_predict/one_frame/480x640", 2.0) - 3.0).abs() < 1e-12);
        assert!((allowed_factor("predict/one_thread/480x640", 2.0) - 2.0).abs() < 1e-12);
    }

    /// A run on a machine `machine` times slower than the baseline's, with
    /// TR prediction made `slowdown` times slower.
    fn run_on(machine: f64, slowdown: f64) -> BenchFile {
        let reference_s = 0.01 * machine;
        BenchFile {
            quick: true,
            reference_s,
            figures: vec![
                Figure::time("tr/predict", 12e-6 * machine * slowdown, "ns/frame", 1e9, reference_s),
                Figure::time("gp/fit", 0.025 * machine, "ns/iter", 1e9, reference_s),
                Figure { name: "fit/peak".into(), median: 3e8, unit: "bytes".into(), normalised: 3e8 },
            ],
        }
    }

    fn file(slowdown: f64) -> BenchFile {
        run_on(1.0, slowdown)
    }

    #[test]
    fn a_file_survives_a_save_and_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bench.json");
        let saved = file(1.0);
        saved.save(&path).unwrap();
        let loaded = BenchFile::load(&path).unwrap();
        // serde_json's default float parsing may differ in the last bit.
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * a.abs().max(b.abs());
        assert_eq!((loaded.quick, loaded.figures.len()), (saved.quick, saved.figures.len()));
        assert!(close(loaded.reference_s, saved.reference_s));
        for (l, s) in loaded.figures.iter().zip(&saved.figures) {
            assert_eq!((&l.name, &l.unit), (&s.name, &s.unit));
            assert!(close(l.median, s.median) && close(l.normalised, s.normalised), "{l:?} vs {s:?}");
        }
    }

    #[test]
    fn an_injected_threefold_slowdown_fails_and_noise_does_not() {
        let baseline = file(1.0);
        let slow = compare(&file(3.0), &baseline, 2.0);
        assert_eq!(slow.regressions.len(), 1, "{}", slow.table);
        assert_eq!(slow.regressions[0].0, "tr/predict");
        assert!((slow.regressions[0].1 - 3.0).abs() < 1e-9);
        assert!(compare(&file(1.6), &baseline, 2.0).regressions.is_empty());
    }

    #[test]
    fn a_slower_machine_is_not_a_regression() {
        let c = compare(&run_on(3.0, 1.0), &file(1.0), 2.0);
        assert!(c.regressions.is_empty(), "{}", c.table);
        assert_eq!(compare(&run_on(3.0, 3.0), &file(1.0), 2.0).regressions.len(), 1);
    }

    #[test]
    fn fewer_cells_sustained_is_worse_and_more_is_not() {
        let with_cells = |cells: f64| {
            let mut run = file(1.0);
            run.figures.push(Figure::as_measured("live/max_cells_30fps", cells, "cells"));
            run
        };
        let fewer = compare(&with_cells(32.0), &with_cells(128.0), 2.0);
        assert_eq!(fewer.regressions.len(), 1, "{}", fewer.table);
        assert!((fewer.regressions[0].1 - 4.0).abs() < 1e-12);
        assert!(compare(&with_cells(256.0), &with_cells(128.0), 2.0).regressions.is_empty());
    }

    #[test]
    fn figures_in_one_file_only_are_listed_but_do_not_fail() {
        let mut new = file(1.0);
        new.figures.remove(1);
        new.figures.push(Figure::time("cnn/predict", 1e-3, "ns/frame", 1e9, 0.01));
        let c = compare(&new, &file(1.0), 2.0);
        assert!(c.regressions.is_empty());
        assert!(c.table.contains("| cnn/predict | - |") && c.table.contains("not measured"), "{}", c.table);
    }

    #[test]
    fn a_file_of_another_schema_is_refused_by_field() {
        let error = format!("{:#}", BenchFile::from_json(&json!({"schema": "other"})).unwrap_err());
        assert!(error.contains("schema"), "{error}");
        let error = BenchFile::from_json(
            &json!({"schema": SCHEMA, "reference": {"median_s": 1.0}, "figures": [{"name": "x"}]}),
        )
        .unwrap_err();
        let error = format!("{error:#}");
        assert!(error.contains("figures[0].unit"), "{error}");
    }
}
