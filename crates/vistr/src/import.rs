//! `vistr import bag` and `vistr import frames`: recordings of a real cell made a dataset
//! (docs/import.md).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use vistr_data::{AngleUnit, ObjectIds};
use vistr_import::{
    BagImport, Clock, FramesImport, ImportReport, JointSelection, LabelOptions, MaskSource, RunList, Source,
    import_bags, import_frames, read_run_list,
};

#[derive(Subcommand)]
pub enum ImportCommand {
    /// A rosbag2 recording (a bag folder, or one .mcap / .db3 file): joint states and masks.
    Bag(BagArgs),
    /// A tracker's mask folder (SAM-Track's NNNNN.png) and a controller log (CSV) at its own rate.
    Frames(FramesArgs),
}

#[derive(Args)]
pub struct BagArgs {
    /// The bag: one run (give its labels with --kind ...); or none, with --runs FILE.toml.
    #[arg(value_name = "BAG", required_unless_present = "runs", conflicts_with = "runs")]
    bag: Option<PathBuf>,
    /// The `sensor_msgs/msg/JointState` topic.
    #[arg(long, value_name = "TOPIC", default_value = "/joint_states")]
    joint_topic: String,
    /// The masks' topic: `sensor_msgs/msg/Image` (mono8, 8UC1, mono16, 16UC1 labels) or
    /// `sensor_msgs/msg/CompressedImage` (PNG).
    #[arg(long, value_name = "TOPIC", required_unless_present = "mask_dir", conflicts_with = "mask_dir")]
    mask_topic: Option<String>,
    /// A tracker's masks folder instead (NNNNN.png), mask k being the tracker's output for the
    /// k-th message of --camera-topic.
    #[arg(long, value_name = "DIR", requires = "camera_topic")]
    mask_dir: Option<PathBuf>,
    /// With --mask-dir: the camera topic the tracker ran on, whose stamps time the masks.
    #[arg(long, value_name = "TOPIC", requires = "mask_dir")]
    camera_topic: Option<String>,
    /// Which clock times messages: `header` (header.stamp, the sensors' own) or `receive`
    /// (when the recorder got them, for drivers that leave the stamp zero).
    #[arg(long, value_enum, default_value_t = ClockArg::Header)]
    clock: ClockArg,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Args)]
pub struct FramesArgs {
    /// The masks folder: one run (give its labels with --kind ...); or none, with --runs FILE.toml.
    #[arg(value_name = "MASKS_DIR", required_unless_present = "runs", conflicts_with = "runs", requires = "encoder")]
    masks: Option<PathBuf>,
    /// The controller log: a header row with a time column (seconds) and one column per joint.
    #[arg(long, value_name = "FILE.csv")]
    encoder: Option<PathBuf>,
    /// The masks' times: a CSV with columns frame,time_s, on the controller log's clock.
    #[arg(long, value_name = "FILE.csv", conflicts_with = "camera_start_s")]
    frame_times: Option<PathBuf>,
    /// Or the first mask's time on the controller log's clock (seconds); the others follow at --fps.
    #[arg(long, value_name = "SECONDS", requires = "fps")]
    camera_start_s: Option<f64>,
    /// The controller log's time column.
    #[arg(long, value_name = "NAME", default_value = "time_s")]
    time_column: String,
    /// The unit of the controller log's angles: deg or rad.
    #[arg(long, value_name = "UNIT")]
    angle_unit: String,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Args)]
struct CommonArgs {
    /// The dataset folder to write (must not exist, or be empty).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Many runs: a TOML run list with each run's source, labels and time range (docs/import.md).
    #[arg(long, value_name = "FILE.toml")]
    runs: Option<PathBuf>,
    /// The dataset's joints, in column order (by name; others are ignored) [default: every
    /// joint of the first reading, in its order].
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    joints: Vec<String>,
    /// A recording's joint name mapped onto the dataset's, FROM=TO (repeatable).
    #[arg(long, value_name = "FROM=TO", value_parser = JointSelection::parse_rename)]
    rename_joint: Vec<(String, String)>,
    /// The palette indices (label values) that are the robot, such as 1,3 (SAM-Track's object
    /// ids) [default: every non-zero label].
    #[arg(long, value_name = "IDS")]
    object_ids: Option<ObjectIds>,
    /// The farthest (milliseconds) a frame may be from the joint readings interpolated to it.
    #[arg(long, value_name = "MS", default_value_t = 25.0)]
    max_skew_ms: f64,
    /// The camera rate [default: measured from the masks' times].
    #[arg(long, value_name = "FPS")]
    fps: Option<f64>,
    /// The robot model written to the manifest [default: the run list's, or `unknown`].
    #[arg(long, value_name = "NAME")]
    robot: Option<String>,
    /// Frames of one nominal cycle [default: the run list's, or the runs' frames / cycles].
    #[arg(long, value_name = "FRAMES")]
    cycle_length: Option<usize>,
    /// One run: its id [default: the bag's or folder's name].
    #[arg(long, value_name = "ID", conflicts_with = "runs")]
    id: Option<String>,
    /// One run: `nominal` or `attack` (never guessed).
    #[arg(long, value_name = "KIND", conflicts_with = "runs")]
    kind: Option<String>,
    /// One nominal run: `fit` or `holdout`.
    #[arg(long, value_name = "SPLIT", conflicts_with = "runs")]
    split: Option<String>,
    /// One run: how many cycles it holds.
    #[arg(long, value_name = "N", conflicts_with = "runs")]
    cycles: Option<usize>,
    /// One attack run: its type (replay, injection, ...).
    #[arg(long, value_name = "TYPE", conflicts_with = "runs")]
    attack_type: Option<String>,
    /// One attack run: its first attacked frame.
    #[arg(long, value_name = "FRAME", conflicts_with_all = ["runs", "onset_s"])]
    onset_frame: Option<usize>,
    /// One attack run: its start, seconds from the run's first frame.
    #[arg(long, value_name = "SECONDS", conflicts_with = "runs")]
    onset_s: Option<f64>,
    /// One attack run: the physical deviation.
    #[arg(long, value_name = "CM", conflicts_with = "runs")]
    severity_cm: Option<f64>,
    /// One run: where it starts, seconds from the recording's first mask.
    #[arg(long, value_name = "SECONDS", conflicts_with = "runs")]
    start_s: Option<f64>,
    /// One run: where it ends (exclusive), seconds from the recording's first mask.
    #[arg(long, value_name = "SECONDS", conflicts_with = "runs")]
    end_s: Option<f64>,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum ClockArg {
    Header,
    Receive,
}

impl CommonArgs {
    /// The run list: the sidecar's, or one run from the label options.
    fn run_list(&self, one: Option<(&Path, Source)>) -> anyhow::Result<RunList> {
        let mut list = match (&self.runs, one) {
            (Some(path), _) => read_run_list(path)?,
            (None, Some((path, source))) => {
                let id = match &self.id {
                    Some(id) => id.clone(),
                    None => run_id_of(path)?,
                };
                let labels = LabelOptions {
                    kind: self.kind.clone(),
                    split: self.split.clone(),
                    cycles: self.cycles,
                    attack_type: self.attack_type.clone(),
                    onset_frame: self.onset_frame,
                    onset_s: self.onset_s,
                    severity_cm: self.severity_cm,
                    start_s: self.start_s,
                    end_s: self.end_s,
                };
                RunList { robot: None, cycle_length: None, runs: vec![labels.run_spec(id, source)?] }
            }
            (None, None) => anyhow::bail!("give a recording, or a run list with --runs FILE.toml"),
        };
        if self.robot.is_some() {
            list.robot.clone_from(&self.robot);
        }
        if self.cycle_length.is_some() {
            list.cycle_length = self.cycle_length;
        }
        Ok(list)
    }

    fn joints(&self) -> JointSelection {
        JointSelection { joints: self.joints.clone(), renames: self.rename_joint.clone() }
    }

    fn max_skew_ns(&self) -> anyhow::Result<i64> {
        anyhow::ensure!(
            self.max_skew_ms.is_finite() && self.max_skew_ms >= 0.0,
            "--max-skew-ms {} must be >= 0",
            self.max_skew_ms
        );
        Ok((self.max_skew_ms * 1e6).round() as i64)
    }

    fn fps(&self) -> anyhow::Result<Option<f64>> {
        if let Some(fps) = self.fps {
            anyhow::ensure!(fps.is_finite() && fps > 0.0, "--fps {fps} must be > 0");
        }
        Ok(self.fps)
    }
}

/// A run id from a bag's or folder's name: its file stem, with characters a run id cannot
/// hold refused rather than changed.
fn run_id_of(path: &Path) -> anyhow::Result<String> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let stem = name.split('.').next().unwrap_or_default().to_string();
    anyhow::ensure!(
        !stem.is_empty() && stem.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b)),
        "{}: cannot make a run id of this name; give one with --id",
        path.display()
    );
    Ok(stem)
}

/// Runs the command.
pub fn run(command: ImportCommand) -> anyhow::Result<()> {
    let report = match command {
        ImportCommand::Bag(args) => {
            let one = args.bag.as_deref().map(|bag| (bag, Source::Bag(bag.to_path_buf())));
            let list = args.common.run_list(one)?;
            let masks = match (&args.mask_topic, &args.mask_dir, &args.camera_topic) {
                (Some(topic), None, _) => MaskSource::Topic(topic.clone()),
                (None, Some(masks), Some(camera)) => {
                    MaskSource::Folder { masks: masks.clone(), camera_topic: camera.clone() }
                }
                _ => anyhow::bail!("give the masks: --mask-topic TOPIC, or --mask-dir DIR with --camera-topic TOPIC"),
            };
            let options = BagImport {
                joint_topic: args.joint_topic.clone(),
                masks,
                joints: args.common.joints(),
                object_ids: args.common.object_ids.clone(),
                max_skew_ns: args.common.max_skew_ns()?,
                clock: match args.clock {
                    ClockArg::Header => Clock::Header,
                    ClockArg::Receive => Clock::Receive,
                },
                fps: args.common.fps()?,
            };
            import_bags(&list, &options, &args.common.out, |step| eprintln!("{step}"))
        }
        ImportCommand::Frames(args) => {
            let one = match (&args.masks, &args.encoder) {
                (Some(masks), Some(encoder)) => Some((
                    masks.as_path(),
                    Source::Frames {
                        masks: masks.clone(),
                        encoder: encoder.clone(),
                        frame_times: args.frame_times.clone(),
                        camera_start_s: args.camera_start_s,
                    },
                )),
                _ => None,
            };
            let list = args.common.run_list(one)?;
            let angle_unit = AngleUnit::parse(&args.angle_unit)
                .with_context(|| format!("--angle-unit {}: deg or rad", args.angle_unit))?;
            let options = FramesImport {
                time_column: args.time_column.clone(),
                angle_unit,
                joints: args.common.joints(),
                object_ids: args.common.object_ids.clone(),
                max_skew_ns: args.common.max_skew_ns()?,
                fps: args.common.fps()?,
            };
            import_frames(&list, &options, &args.common.out, |step| eprintln!("{step}"))
        }
    }?;
    print_report(&report);
    Ok(())
}

fn print_report(report: &ImportReport) {
    for run in &report.runs {
        println!("{}: {} frames from {} ({} joint readings)", run.id, run.frames, run.source, run.readings);
        if run.unrelated_readings > 0 {
            println!("  {} readings skipped: they hold none of the dataset's joints", run.unrelated_readings);
        }
        if !run.left_out.is_empty() {
            println!("  {} frames left out, without joint readings within the skew:", run.left_out.len());
            for left in run.left_out.iter().take(5) {
                println!("    {} at {:.3} s: {}", left.mask, left.time_s, left.reason);
            }
            if run.left_out.len() > 5 {
                println!("    ... and {} more (all in {})", run.left_out.len() - 5, vistr_import::REPORT_FILE);
            }
        }
    }
    let fps = if report.measured_fps { "measured" } else { "given" };
    println!(
        "wrote {} ({} runs, {:.3} fps {fps}); check it with `vistr check --data {}`",
        report.dataset.display(),
        report.runs.len(),
        report.fps,
        report.dataset.display()
    );
}
