//! Project automation for vistr (matklad's cargo-xtask convention).
//!
//! Run as `cargo xtask <command>`; see `cargo xtask --help`.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use clap::{Parser, Subcommand};

mod eval;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "vistr project automation")]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Subcommand)]
enum Task {
    /// The paper's evaluation end to end: data, four methods, report.json, report.md.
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
        /// Cross-fitting folds of the CNN (TR leaves each fit run out).
        #[arg(long, default_value_t = 2)]
        cnn_folds: usize,
    },
    /// Run the criterion benchmarks on 2 threads, as CI and users measure them.
    Bench {
        /// Only this package's benchmarks (default: every package that has some).
        #[arg(long, short)]
        package: Option<String>,
        /// Extra arguments passed to criterion (after `--`).
        #[arg(last = true)]
        criterion_args: Vec<String>,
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
    if let Err(message) = std::env::set_current_dir(&root) {
        eprintln!("error: cannot enter the workspace root {}: {message}", root.display());
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Task::Eval { data, out, quick, threshold, seed, cnn_folds } => eval::run(&eval::EvalOptions {
            data,
            out: if out.is_absolute() { out } else { root.join(out) },
            quick,
            threshold: match threshold {
                ThresholdArg::Calibrated => vistr_detect::ThresholdRule::Calibrated,
                ThresholdArg::Chi2 => vistr_detect::ThresholdRule::Chi2,
            },
            seed,
            cnn_folds,
        }),
        Task::Bench { package, criterion_args } => bench(package.as_deref(), &criterion_args),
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

fn bench(package: Option<&str>, criterion_args: &[String]) -> Result<(), String> {
    let mut command = Command::new(env!("CARGO"));
    command.arg("bench");
    match package {
        Some(package) => command.args(["-p", package]),
        None => command.arg("--workspace"),
    };
    command.arg("--").args(criterion_args);
    // The benchmark machine of record has 2 cores; measure on 2 threads everywhere.
    command.env("RAYON_NUM_THREADS", "2");
    let status = command.status().map_err(|e| format!("cannot run cargo bench: {e}"))?;
    if status.success() { Ok(()) } else { Err(format!("cargo bench failed ({status})")) }
}
