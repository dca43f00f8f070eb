//! `vistr`: the command line of the ViSTR-GP cyberattack detector.
//!
//! Every command prints what it did on standard output, problems on standard
//! error, and exits non-zero on any problem.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use vistr_data::CacheLocation;

mod check;
mod detect;
mod fit;
mod import;
mod inspect;
mod simulate;
mod watch;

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
    /// Fit a detector on a dataset's nominal fit runs and save it to a model file.
    Fit(FitArgs),
    /// Stream runs through a fitted detector: one CSV row per frame, and a summary.
    Detect(DetectArgs),
    /// Print what a model file holds.
    Inspect(InspectArgs),
    /// Make a dataset of a real cell's recordings: rosbag2 bags, or tracker masks with a
    /// controller log (docs/import.md).
    #[command(subcommand)]
    Import(Box<import::ImportCommand>),
    /// Run fitted detectors on live feeds: one CSV row per frame as it is decided,
    /// checkpointed, resumed after a restart; SIGINT or SIGTERM stops it gracefully.
    Watch(WatchArgs),
}

#[derive(Args)]
struct WatchArgs {
    /// Many cells from a config file (TOML, or JSON when it ends in .json; docs/live.md).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["model", "feed", "checkpoint", "out", "cell", "angle_unit", "max_skew", "client_id", "mqtt_ca", "mqtt_cert", "mqtt_key", "mqtt_username", "mqtt_password_file"])]
    config: Option<PathBuf>,
    /// One cell's model file (`vistr fit --out`).
    #[arg(long, value_name = "MODEL", required_unless_present_any = ["config", "models"])]
    model: Option<PathBuf>,
    /// A fleet worker's models folder (`<cell>.vmodel` each), with --feed kafka://...
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "model", "checkpoint", "out", "cell"])]
    models: Option<PathBuf>,
    /// A fleet worker's consumer group.
    #[arg(long, value_name = "GROUP", default_value = "vistr-fleet", requires = "models")]
    group: String,
    /// A fleet worker: after how long without a heartbeat its partitions go to the others.
    #[arg(long, value_name = "SECONDS", default_value_t = 10.0, requires = "models")]
    session_timeout: f64,
    /// Its feed: `dir:RUN_DIR`, a run folder a tracker writes frame by frame, or
    /// `mqtt://HOST:PORT[/PREFIX]`, the cell's topics on a broker (`mqtts://` over TLS,
    /// port 8883 by default; docs/live.md); or, with
    /// --models, `kafka://HOST:PORT[,HOST:PORT...][/PREFIX]`, a fleet worker (docs/fleet.md).
    #[arg(long, value_name = "FEED", required_unless_present = "config")]
    feed: Option<String>,
    /// The report CSV, appended to (a restart goes on in it), or - for standard output.
    #[arg(long, value_name = "FILE.csv", required_unless_present_any = ["config", "models"])]
    out: Option<PathBuf>,
    /// Where the cell's state is kept: resumed from when it exists.
    #[arg(long, value_name = "FILE", required_unless_present_any = ["config", "models"])]
    checkpoint: Option<PathBuf>,
    /// The cell's id in the report.
    #[arg(long, value_name = "ID", default_value = "cell")]
    cell: String,
    /// The unit of the feed's angles: deg or rad.
    #[arg(long, value_name = "UNIT", default_value = "deg")]
    angle_unit: String,
    /// The largest gap (seconds) between a mask and a reading paired with it [default: one frame period].
    #[arg(long, value_name = "SECONDS")]
    max_skew: Option<f64>,
    /// The MQTT client id of the watch's persistent session (one watch per id).
    #[arg(long, value_name = "ID", default_value = vistr_live::config::DEFAULT_CLIENT_ID)]
    client_id: String,
    /// mqtts:// feeds: the CA certificates (PEM) of the broker's certificate [default: the
    /// system's trusted roots].
    #[arg(long, value_name = "FILE.pem")]
    mqtt_ca: Option<PathBuf>,
    /// mqtts:// feeds: the watch's own certificate chain (PEM), for a broker that requires one.
    #[arg(long, value_name = "FILE.pem", requires = "mqtt_key")]
    mqtt_cert: Option<PathBuf>,
    /// The private key (PEM) of --mqtt-cert.
    #[arg(long, value_name = "FILE.pem", requires = "mqtt_cert")]
    mqtt_key: Option<PathBuf>,
    /// The user name given to the MQTT broker.
    #[arg(long, value_name = "NAME")]
    mqtt_username: Option<String>,
    /// A file whose first line is the MQTT password (not given on the command line, where
    /// the machine's other users would see it).
    #[arg(long, value_name = "FILE", requires = "mqtt_username")]
    mqtt_password_file: Option<PathBuf>,
    /// How long (dir: feeds) a mask that does not decode is retried once the next frame is
    /// complete, and a frame waits for its encoder row once the next mask decodes.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    grace: f64,
}

#[derive(Args)]
struct FitArgs {
    /// The dataset folder (holding `dataset.json`).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// The model file to write.
    #[arg(long, value_name = "MODEL")]
    out: PathBuf,
    /// The vision state estimator.
    #[arg(long, value_enum, default_value_t = EstimatorArg::Tr)]
    estimator: EstimatorArg,
    /// The paper's method exactly (ViSTR-GP): one bilinear term, MVGP
    /// residuals, each frame's g_t tested on its own. Without it, vistr's
    /// recommended detector: 3 bilinear terms, phase-indexed residuals along
    /// the phase tracked from vision, and a CUSUM with k 0.5 (docs/detector.md).
    #[arg(long, conflicts_with_all = ["residuals", "mewma", "cusum", "glr", "per_frame", "terms"])]
    paper: bool,
    /// The tensor regression's number of bilinear terms R (the paper's model
    /// has 1) [default: 3].
    #[arg(long, value_name = "R")]
    terms: Option<usize>,
    /// The residual model [default: phase].
    #[arg(long, value_enum)]
    residuals: Option<ResidualsArg>,
    /// Test each frame's statistic on its own, without accumulating evidence.
    #[arg(long, conflicts_with_all = ["mewma", "cusum", "glr"])]
    per_frame: bool,
    /// Cross-fit the estimator in K folds by run for the residual model
    /// (default for tr: leave each fit run out in turn).
    #[arg(long, value_name = "K", conflicts_with = "hold_out")]
    folds: Option<usize>,
    /// Fit the estimator on the other fit runs and the residual model on N
    /// held-out ones (default for cnn: half of them).
    #[arg(long, value_name = "N")]
    hold_out: Option<usize>,
    /// Test the MEWMA of the standardized innovations with this smoothing
    /// (in (0, 1]; about 2/LAMBDA frames of memory) instead of each frame's g_t.
    #[arg(long, value_name = "LAMBDA", conflicts_with_all = ["cusum", "glr"])]
    mewma: Option<f64>,
    /// Test Crosier's multivariate CUSUM of the standardized innovations
    /// with reference value K (Mahalanobis units, about half the shift to
    /// catch) [default: 0.5].
    #[arg(long, value_name = "K", conflicts_with = "glr")]
    cusum: Option<f64>,
    /// Test the windowed GLR of a mean shift begun within the last W frames.
    #[arg(long, value_name = "W")]
    glr: Option<usize>,
    /// Clean every mask before the estimator: a comma-separated list of
    /// `medianN` (causal temporal median of N frames, N odd), `open` and
    /// `close` (3 x 3), applied in that order, or `none`.
    #[arg(long, value_name = "STEPS", value_parser = parse_cleanup)]
    clean: Option<vistr_data::MaskCleanup>,
    /// Add the image-space channel (the mask's Tucker coefficients against
    /// their nominal model at the tracked phase, CUSUM), fused with the
    /// joint-space test at alpha/2 each. Needs the phase-indexed residuals.
    #[arg(long, conflicts_with = "paper")]
    image: bool,
    /// Target false-alarm rate per frame.
    #[arg(long, default_value_t = 0.005)]
    alpha: f64,
    /// How the threshold is chosen: a parametric bootstrap of the fit that
    /// keeps the false-alarm rate on new data at or below alpha with the
    /// given confidence (docs/detector.md), the empirical quantile of
    /// leave-run-out nominal statistics, or the chi2_J quantile.
    #[arg(long, value_enum, default_value_t = ThresholdArg::Bootstrap)]
    threshold: ThresholdArg,
    /// The bootstrap threshold's confidence: the share of refitted detectors
    /// whose false-alarm rate on new data it holds at or below alpha.
    #[arg(long, value_name = "P", default_value_t = 0.9)]
    confidence: f64,
    /// The bootstrap's number of refits of the residual model.
    #[arg(long, value_name = "N", default_value_t = 200)]
    draws: usize,
    #[command(flatten)]
    cache: CacheArgs,
}

#[derive(Args)]
struct DetectArgs {
    /// The model file (`vistr fit --out`).
    #[arg(long, value_name = "MODEL")]
    model: PathBuf,
    /// The dataset folder.
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Only these runs (repeatable; default: every run the model was not fitted on).
    #[arg(long = "run", value_name = "ID")]
    runs: Vec<String>,
    /// The CSV file to write (written whole or not at all), or - for standard output.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
    #[command(flatten)]
    cache: CacheArgs,
}

#[derive(Args)]
struct InspectArgs {
    /// The model file.
    model: PathBuf,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum EstimatorArg {
    /// Tensor regression (the paper's method).
    Tr,
    /// The paper's CNN baseline (trained on downsampled masks; see docs/cnn.md).
    Cnn,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum ResidualsArg {
    /// The matrix-variate GP's one-step predictive (ViSTR-GP, the paper's).
    Mvgp,
    /// One Gaussian for every frame (the paper's baselines).
    Iid,
    /// A Gaussian per frame of the cycle, not conditioned on the cycle so far.
    Phase,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum ThresholdArg {
    /// The parametric bootstrap of the fit.
    Bootstrap,
    /// The empirical quantile of leave-run-out nominal statistics.
    Calibrated,
    /// The chi2_J quantile.
    Chi2,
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
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    out: Option<PathBuf>,
    /// A named configuration: `paper` (480 x 640, about 634 frames a cycle), `paper-noisy`
    /// (twice its tracker noise), `paper-sam` (tracker noise at the paper's SAM-Track level)
    /// or `small` (120 x 160, about 150 frames a cycle, a short run list) [default: paper].
    #[arg(long, value_enum)]
    preset: Option<PresetArg>,
    /// A whole simulator configuration as JSON instead of a preset (start from
    /// `--print-config`).
    #[arg(long, value_name = "FILE.json", conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// Write the configuration (the preset's, or the checked `--config` file) as JSON to
    /// standard output and exit without simulating.
    #[arg(long)]
    print_config: bool,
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
    PaperNoisy,
    PaperSam,
    Small,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", chain(&error));
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Watch(args) => watch::run(args),
        Command::Import(command) => import::run(*command),
        Command::Check(args) => check::run(&args.data, args.cache.location()),
        Command::Simulate(args) => {
            let source = match (args.config, args.preset) {
                (Some(path), _) => simulate::Source::File(path),
                (None, preset) => simulate::Source::Preset(match preset.unwrap_or(PresetArg::Paper) {
                    PresetArg::Paper => vistr_sim::Preset::Paper,
                    PresetArg::PaperNoisy => vistr_sim::Preset::PaperNoisy,
                    PresetArg::PaperSam => vistr_sim::Preset::PaperSam,
                    PresetArg::Small => vistr_sim::Preset::Small,
                }),
            };
            match (args.print_config, args.out) {
                (true, _) => simulate::print_config(&source),
                (false, Some(out)) => simulate::run(&out, &source, args.seed, args.preview.as_deref()),
                (false, None) => unreachable!("clap requires --out without --print-config"),
            }
        }
        Command::Fit(args) => {
            let residual_source = match (args.folds, args.hold_out) {
                (Some(k), _) => Some(vistr_detect::ResidualSource::CrossFit { folds: Some(k) }),
                (None, Some(n)) => Some(vistr_detect::ResidualSource::HoldOut { runs: Some(n) }),
                (None, None) => None,
            };
            let estimator = match args.estimator {
                EstimatorArg::Tr => fit::EstimatorChoice::TensorRegression {
                    terms: args.terms.unwrap_or(if args.paper { 1 } else { vistr_detect::RECOMMENDED_TERMS }),
                },
                EstimatorArg::Cnn => fit::EstimatorChoice::Cnn,
            };
            let base = if args.paper {
                vistr_detect::DetectorSettings::paper()
            } else {
                vistr_detect::DetectorSettings::default()
            };
            use vistr_detect::ResidualSettings;
            let image = args.image.then(vistr_detect::ImageChannelSettings::default);
            let residuals = match (args.residuals, image) {
                (None, None) => base.residuals.clone(),
                (None | Some(ResidualsArg::Phase), image) => ResidualSettings::phase_with(image),
                (Some(ResidualsArg::Mvgp), None) => ResidualSettings::mvgp(),
                (Some(ResidualsArg::Iid), None) => ResidualSettings::Iid,
                (Some(other), Some(_)) => {
                    let name = if matches!(other, ResidualsArg::Mvgp) { "mvgp" } else { "iid" };
                    anyhow::bail!(
                        "--image needs the phase-indexed residual model (the channel is indexed by the phase tracked \
                         from vision), not --residuals {name}"
                    );
                }
            };
            let settings = vistr_detect::DetectorSettings {
                residual_source,
                residuals,
                threshold: match args.threshold {
                    ThresholdArg::Bootstrap => vistr_detect::ThresholdSettings::Bootstrap {
                        bootstrap: vistr_detect::BootstrapSettings {
                            confidence: args.confidence,
                            draws: args.draws,
                            ..Default::default()
                        },
                        generator: vistr_detect::GeneratorSettings::default(),
                    },
                    ThresholdArg::Calibrated => vistr_detect::ThresholdSettings::Calibrated,
                    ThresholdArg::Chi2 => vistr_detect::ThresholdSettings::Chi2,
                },
                alpha: args.alpha,
                accumulation: match (args.mewma, args.cusum, args.glr, args.per_frame) {
                    (Some(lambda), _, _, _) => vistr_detect::Accumulation::Mewma { lambda },
                    (None, Some(k), _, _) => vistr_detect::Accumulation::Cusum { k },
                    (None, None, Some(window), _) => vistr_detect::Accumulation::Glr { window },
                    (None, None, None, true) => vistr_detect::Accumulation::PerFrame,
                    (None, None, None, false) => base.accumulation,
                },
                cleanup: args.clean.unwrap_or(base.cleanup),
                ..base
            };
            if !matches!(settings.residuals, ResidualSettings::Phase { .. })
                && settings.accumulation != vistr_detect::Accumulation::PerFrame
            {
                // Measured, not guessed: docs/detector.md, "A threshold that holds on unseen data".
                eprintln!(
                    "warning: a frame-indexed residual model ({}) with an accumulated test broke its false-alarm \
                     rate on continuous multi-cycle streams (about 3x alpha on the paper preset): prefer --residuals \
                     phase, or the per-frame test",
                    settings.residuals.name()
                );
            }
            fit::run(&args.data, &args.out, estimator, &settings, args.cache.location())
        }
        Command::Detect(args) => detect::run(&args.model, &args.data, &args.runs, &args.out, args.cache.location()),
        Command::Inspect(args) => inspect::run(&args.model),
    }
}

/// `--clean`: `none`, or a comma-separated list of `medianN`, `open`, `close`.
fn parse_cleanup(text: &str) -> Result<vistr_data::MaskCleanup, String> {
    let mut cleanup = vistr_data::MaskCleanup::NONE;
    for step in text.split(',').map(str::trim) {
        match step {
            "none" => {}
            "open" => cleanup.open = true,
            "close" => cleanup.close = true,
            _ => {
                let frames = step
                    .strip_prefix("median")
                    .and_then(|n| n.parse::<usize>().ok())
                    .ok_or_else(|| format!("unknown clean-up step `{step}`: use medianN, open, close or none"))?;
                cleanup.median_frames = frames;
            }
        }
    }
    cleanup.check().map_err(|e| e.to_string())?;
    Ok(cleanup)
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
