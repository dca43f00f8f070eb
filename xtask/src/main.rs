//! Project automation for vistr (matklad's cargo-xtask convention).
//!
//! Run as `cargo xtask <command>`; see `cargo xtask --help`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod eval;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "vistr project automation")]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Subcommand)]
enum Task {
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
        /// `calibrated` (equal empirical false-alarm rates, the paper's protocol) or `chi2`.
        #[arg(long, value_enum, default_value_t = ThresholdArg::Calibrated)]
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
    Calibrated,
    Chi2,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let root = workspace_root();
    // Paths on the command line are relative to where it was typed.
    let invocation = std::env::current_dir().unwrap_or_else(|_| root.clone());
    if let Err(message) = std::env::set_current_dir(&root) {
        eprintln!("error: cannot enter the workspace root {}: {message}", root.display());
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Task::Eval { data, out, quick, threshold, seed } => eval::run(&eval::EvalOptions {
            data,
            out: if out.is_absolute() { out } else { root.join(out) },
            quick,
            threshold: match threshold {
                ThresholdArg::Calibrated => vistr_detect::ThresholdRule::Calibrated,
                ThresholdArg::Chi2 => vistr_detect::ThresholdRule::Chi2,
            },
            seed,
        }),
        Task::Bench { quick, save, compare, factor, package, criterion_args } => {
            let absolute = |p: PathBuf| if p.is_absolute() { p } else { invocation.join(p) };
            let options = bench::BenchOptions {
                quick,
                save: save.map(absolute),
                compare: compare.map(absolute),
                factor,
                package,
                criterion_args,
            };
            match bench::run(&options, &root) {
                Ok(true) => Ok(()),
                Ok(false) => return ExitCode::FAILURE,
                Err(e) => Err(e),
            }
        }
        Task::BenchProbeFit { data } => bench::fit_probe(&data),
        Task::Scaling => bench::scaling(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// The workspace root: xtask lives in `<root>/xtask`.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask sits one level below the workspace root").to_path_buf()
}
