//! Project automation for vistr (matklad's cargo-xtask convention).
//!
//! Run as `cargo xtask <command>`; see `cargo xtask --help`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

mod bench;
mod eval;
mod far;
mod progress;
mod test;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "vistr project automation")]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Subcommand)]
enum Task {
    /// The README's test command: installs what the tests need when it is absent (mosquitto,
    /// Python's paho-mqtt), then runs `cargo test --workspace` with the arguments given.
    Test {
        /// Passed on to `cargo test --workspace` (e.g. `-- --test-threads 1`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        cargo_args: Vec<String>,
    },
    /// The evaluation end to end: data, the paper's four methods and vistr's, report.json, report.md.
    Eval {
        /// A dataset to evaluate (default: simulate the paper preset, or the small one with --quick).
        #[arg(long, value_name = "DIR")]
        data: Option<PathBuf>,
        /// Where the report goes.
        #[arg(long, value_name = "DIR", default_value = "target/eval")]
        out: PathBuf,
        /// The small preset and a shorter CNN training (a smoke test).
        #[arg(long)]
        quick: bool,
        /// The preset simulated without --data: paper, paper-noisy (twice the
        /// tracker noise) or paper-sam (tracker noise at the paper's
        /// SAM-Track level).
        #[arg(long, default_value = "paper", conflicts_with = "quick")]
        preset: String,
        /// `bootstrap` (vistr's default: the false-alarm rate on new data held
        /// at alpha with 90 % confidence), `calibrated` (the leave-run-out
        /// empirical quantile, the paper's protocol) or `chi2`.
        #[arg(long, value_enum, default_value_t = ThresholdArg::Bootstrap)]
        threshold: ThresholdArg,
        /// Seed of the simulated data.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// The benchmark suite on 2 threads: criterion benchmarks, end-to-end
    /// figures, bench.json, and the comparison with a baseline.
    Bench {
        /// Criterion's quick mode and the small preset's fit (about 5 minutes; what CI runs).
        #[arg(long)]
        quick: bool,
        /// Write the figures to this bench.json.
        #[arg(long, value_name = "FILE")]
        save: Option<PathBuf>,
        /// Compare with this bench.json; exit 1 when a normalised figure is worse by more than --factor.
        #[arg(long, value_name = "FILE")]
        compare: Option<PathBuf>,
        /// The tolerated slowdown of a normalised figure (CI machines are noisy).
        #[arg(long, default_value_t = 2.0)]
        factor: f64,
        /// Only this package's criterion benchmarks (no end-to-end figures).
        #[arg(long, short)]
        package: Option<String>,
        /// Extra arguments passed to criterion (after `--`), e.g. a filter.
        #[arg(last = true)]
        criterion_args: Vec<String>,
        /// Only the live figures: `vistr watch`'s latency and the most cells at 30 fps,
        /// through a local mosquitto (about 2 minutes; part of the full suite, never of --quick).
        #[arg(long, conflicts_with_all = ["quick", "package", "criterion_args"])]
        live: bool,
    },
    /// The false-alarm study of issue 16: seeds x presets x methods, nominal
    /// data only, holdout and hour-long-stream false-alarm rates at the
    /// leave-one-out and the bootstrap thresholds (docs/detector.md).
    Far {
        /// Presets, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "paper,paper-noisy")]
        presets: Vec<String>,
        /// Seeds: a comma-separated list or a range `A-B`.
        #[arg(long, default_value = "0-4")]
        seeds: String,
        /// Methods, comma-separated: default, paper, tr-phase-cusum, cnn-mvgp.
        #[arg(long, value_delimiter = ',', default_value = "default,paper,tr-phase-cusum,cnn-mvgp")]
        methods: Vec<String>,
        /// Where far.md and far.json go.
        #[arg(long, value_name = "DIR", default_value = "target/far")]
        out: PathBuf,
    },
    /// How cost grows with T, H x W and N: timings at several sizes and their exponents (docs/performance.md).
    Scaling,
    /// (internal) The end-to-end fit of `cargo xtask bench`, in its own process.
    #[command(hide = true)]
    BenchProbeFit {
        #[arg(long, value_name = "DIR")]
        data: PathBuf,
    },
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum ThresholdArg {
    Bootstrap,
    Calibrated,
    Chi2,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(true) => ExitCode::SUCCESS,
        // A regression of `bench --compare` or failed tests, already reported.
        Ok(false) => ExitCode::FAILURE,
        Err(error) => {
            eprintln!("error: {}", chain(&error));
            ExitCode::FAILURE
        }
    }
}

/// Runs the command; `Ok(false)` when `bench --compare` found a regression.
fn run(cli: Cli) -> Result<bool> {
    let root = workspace_root();
    // Paths on the command line are relative to where it was typed.
    let invocation = std::env::current_dir().unwrap_or_else(|_| root.clone());
    std::env::set_current_dir(&root).with_context(|| format!("cannot enter the workspace root {}", root.display()))?;
    match cli.command {
        Task::Eval { data, out, quick, preset, threshold, seed } => eval::run(&eval::EvalOptions {
            data,
            out: if out.is_absolute() { out } else { root.join(out) },
            quick,
            preset: preset.parse()?,
            threshold: match threshold {
                ThresholdArg::Bootstrap => vistr_detect::ThresholdRule::Bootstrap,
                ThresholdArg::Calibrated => vistr_detect::ThresholdRule::Calibrated,
                ThresholdArg::Chi2 => vistr_detect::ThresholdRule::Chi2,
            },
            seed,
        })?,
        Task::Bench { quick, save, compare, factor, package, criterion_args, live } => {
            let absolute = |p: PathBuf| if p.is_absolute() { p } else { invocation.join(p) };
            let options = bench::BenchOptions {
                quick,
                save: save.map(absolute),
                compare: compare.map(absolute),
                factor,
                package,
                criterion_args,
                live,
            };
            return bench::run(&options, &root);
        }
        Task::Test { cargo_args } => return test::run(&cargo_args),
        Task::Far { presets, seeds, methods, out } => far::run(&far_options(&presets, &seeds, methods, out, &root)?)?,
        Task::BenchProbeFit { data } => bench::fit_probe(&data)?,
        Task::Scaling => bench::scaling().map_err(anyhow::Error::msg)?,
    }
    Ok(true)
}

fn far_options(
    presets: &[String],
    seeds: &str,
    methods: Vec<String>,
    out: PathBuf,
    root: &Path,
) -> Result<far::FarOptions> {
    let presets = presets.iter().map(|p| p.parse::<vistr_sim::Preset>()).collect::<Result<_, _>>()?;
    let seeds = match seeds.split_once('-') {
        Some((a, b)) => {
            let (a, b): (u64, u64) = (
                a.parse().with_context(|| format!("--seeds {seeds}: not a range A-B"))?,
                b.parse().with_context(|| format!("--seeds {seeds}: not a range A-B"))?,
            );
            (a..=b).collect()
        }
        None => seeds
            .split(',')
            .map(|s| s.trim().parse().with_context(|| format!("--seeds: `{s}` is not a seed")))
            .collect::<Result<_>>()?,
    };
    if let Some(m) = methods.iter().find(|m| !far::METHODS.contains(&m.as_str())) {
        bail!("--methods: unknown method `{m}` (expected one of {})", far::METHODS.join(", "));
    }
    Ok(far::FarOptions { presets, seeds, methods, out: if out.is_absolute() { out } else { root.join(out) } })
}

/// The workspace root: xtask lives in `<root>/xtask`.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask sits one level below the workspace root").to_path_buf()
}

/// The error's context and causes, outermost first, leaving out a cause whose
/// message the one before it already holds (many library errors print their source).
fn chain(error: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in error.chain().map(ToString::to_string) {
        if text.is_empty() {
            text = cause;
        } else if !text.contains(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}
