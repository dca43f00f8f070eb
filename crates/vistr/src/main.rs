//! `vistr`: the command line of the ViSTR-GP cyberattack detector.
//!
//! Every command prints what it did on standard output, problems on standard
//! error, and exits non-zero on any problem.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use vistr_data::CacheLocation;

mod check;
mod simulate;

#[derive(Parser)]
#[command(name = "vistr", version, about = "Vision-based cyberattack detection for robot arms (ViSTR-GP)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Read a whole dataset, print its summary, and report every problem found.
    Check(CheckArgs),
    /// Simulate a six-axis arm's work-cell (nominal cycles and attacks) into a dataset.
    Simulate(SimulateArgs),
}

/// Where the packed mask cache goes.
#[derive(Args, Debug, Clone)]
struct CacheArgs {
    /// Keep the mask cache here instead of `<dataset>/.vistr-cache` (for read-only datasets).
    #[arg(long, value_name = "DIR", conflicts_with = "no_cache")]
    cache_dir: Option<PathBuf>,
    /// Do not read or write the mask cache.
    #[arg(long)]
    no_cache: bool,
}

impl CacheArgs {
    fn location(&self) -> CacheLocation {
        match (&self.cache_dir, self.no_cache) {
            (_, true) => CacheLocation::Off,
            (Some(dir), false) => CacheLocation::Folder(dir.clone()),
            (None, false) => CacheLocation::BesideDataset,
        }
    }
}

#[derive(Args)]
struct CheckArgs {
    /// The dataset folder (holding `dataset.json`).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    #[command(flatten)]
    cache: CacheArgs,
}

#[derive(Args)]
struct SimulateArgs {
    /// The dataset folder to write (must not exist, or be empty).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// `paper` (480 x 640, about 634 frames a cycle) or `small` (120 x 160, about 150).
    #[arg(long, value_enum, default_value_t = PresetArg::Paper)]
    preset: PresetArg,
    /// Seed of every random choice: the same seed writes the same bytes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write a contact sheet of a nominal cycle beside a 5 cm attack.
    #[arg(long, value_name = "FILE.png")]
    preview: Option<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum PresetArg {
    Paper,
    Small,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check(args) => check::run(&args.data, args.cache.location()),
        Command::Simulate(args) => {
            let preset = match args.preset {
                PresetArg::Paper => vistr_sim::Preset::Paper,
                PresetArg::Small => vistr_sim::Preset::Small,
            };
            simulate::run(&args.out, preset, args.seed, args.preview.as_deref())
        }
    }
}
