#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod assemble;
pub mod bag;
mod bag_import;
mod error;
mod frames;
mod joints;
mod mask_image;
mod png_mask;
mod readings;
mod recorded;
pub mod ros;
mod runs;

use std::path::PathBuf;

use serde::Serialize;
use vistr_data::{AngleUnit, DataError, DatasetInfo, ObjectIds};

pub use assemble::{LeftOut, RunReport};
pub use bag_import::{BagImport, Clock, MaskSource, import_bags};
pub use error::{ImportError, Result};
pub use frames::{FramesImport, import_frames, read_controller_log, read_frame_times, tracker_masks};
pub use joints::{JointMap, JointSelection, Picked};
pub use mask_image::image_labels;
pub use readings::{Readings, Unpaired};
pub use recorded::RecordedMask;
pub use runs::{Label, LabelOptions, Onset, RunList, RunSpec, Source, read_run_list};

/// The file beside `dataset.json` that records where each run came from and which frames
/// were left out.
pub const REPORT_FILE: &str = "import.json";

/// What an import wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportReport {
    /// The dataset's folder.
    pub dataset: PathBuf,
    /// The camera rate written to the manifest.
    pub fps: f64,
    /// Whether it was measured from the masks' times (rather than given).
    pub measured_fps: bool,
    /// Each run, in the manifest's order.
    pub runs: Vec<RunReport>,
}

impl ImportReport {
    /// Frames left out in all runs.
    pub fn left_out(&self) -> usize {
        self.runs.iter().map(|r| r.left_out.len()).sum()
    }
}

/// The manifest's dataset facts: a cycle's length defaults to the frames per cycle the runs hold.
fn dataset_info(
    list: &RunList,
    joints: &[String],
    angle_unit: AngleUnit,
    fps: f64,
    (height, width): (usize, usize),
    pairings: &[assemble::Pairing],
    object_ids: Option<ObjectIds>,
) -> DatasetInfo {
    let frames: usize = pairings.iter().map(|p| p.kept.len()).sum();
    let cycles: usize = list.runs.iter().map(|r| r.cycles).sum();
    DatasetInfo {
        robot: list.robot.clone().unwrap_or_else(|| "unknown".into()),
        joints: joints.to_vec(),
        angle_unit,
        fps,
        height,
        width,
        cycle_length: list.cycle_length.unwrap_or_else(|| (frames as f64 / cycles as f64).round().max(1.0) as usize),
        object_ids,
    }
}

/// An I/O failure on `path`, as the dataset writer reports its own.
fn io_error(path: &std::path::Path, source: std::io::Error) -> DataError {
    DataError::Io { path: path.to_path_buf(), source }
}

/// Writes the report into the finished dataset, through a temporary file renamed into place.
fn write_report(report: &ImportReport) -> Result<()> {
    let path = report.dataset.join(REPORT_FILE);
    let staging = report.dataset.join(format!(".{REPORT_FILE}.partial"));
    let text = serde_json::to_string_pretty(report).expect("a report serializes");
    std::fs::write(&staging, text + "\n").map_err(|e| io_error(&staging, e))?;
    std::fs::rename(&staging, &path).map_err(|e| io_error(&path, e))?;
    Ok(())
}
