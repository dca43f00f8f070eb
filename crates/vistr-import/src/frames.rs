//! `vistr import frames`: a tracker's mask folder and a controller log at its own rate made
//! a run.
//!
//! SAM-Track writes one `NNNNN.png` per video frame (and `*_new.png` extras, ignored), with no
//! timestamps; the controller logs a CSV with its own time column, at its own rate. The
//! masks' times come from a `frame,time_s` CSV written beside the video, or from the camera
//! rate and the first frame's time, both on the controller log's clock. Then the rule of
//! every importer applies: readings interpolated to each frame within the maximum skew,
//! frames without them left out and reported.

use std::path::{Path, PathBuf};

use vistr_data::{AngleUnit, DatasetWriter, LabelMask, Mask, ObjectIds};

use crate::assemble::{Pairing, RunAssembly, RunReport, camera_rate, pair};
use crate::error::{ImportError, Result};
use crate::joints::{JointMap, JointSelection, Picked};
use crate::png_mask::png_size;
use crate::readings::Readings;
use crate::runs::{RunList, Source};
use crate::{ImportReport, dataset_info, io_error, write_report};

/// How to read the controller logs and masks; the run list says which and what each run is.
#[derive(Debug, Clone)]
pub struct FramesImport {
    /// The controller log's time column (seconds).
    pub time_column: String,
    /// The unit of the controller log's angles.
    pub angle_unit: AngleUnit,
    /// Which joints (columns), in what order, under which names.
    pub joints: JointSelection,
    /// The palette indices (label values) that are the robot; `None`: every non-zero one.
    pub object_ids: Option<ObjectIds>,
    /// The farthest a frame may be from the readings it is interpolated between.
    pub max_skew_ns: i64,
    /// The camera rate: needed to time masks by `camera_start_s`, measured from frame
    /// times otherwise.
    pub fps: Option<f64>,
}

/// The mask files of a tracker's folder, in frame order (`NNNNN.png`, 5 or more digits,
/// numbered from 0 without gaps; other files ignored).
///
/// # Errors
/// A gap, a mixed zero-pad width or an unreadable folder, naming the file.
pub fn tracker_masks(folder: &Path) -> Result<Vec<PathBuf>> {
    let files = vistr_data::list_masks(folder, None).map_err(|mut errors| ImportError::Data(errors.remove(0)))?;
    if files.is_empty() {
        return Err(ImportError::input(folder, None, "no mask files (NNNNN.png) in this folder"));
    }
    Ok(files.into_iter().map(|f| f.path).collect())
}

/// Reads a controller log: a header naming a time column and the joints, one row per reading.
///
/// # Errors
/// No time column, a joint the header lacks, a cell that is not a finite number, naming the
/// file, line and column.
pub fn read_controller_log(path: &Path, options: &FramesImport) -> Result<(JointMap, Readings)> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| ImportError::input(path, None, e.to_string()))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| ImportError::input(path, Some(1), e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let time = header.iter().position(|h| *h == options.time_column).ok_or_else(|| {
        ImportError::input(
            path,
            Some(1),
            format!("no time column `{}` (the header has {header:?}); name it with --time-column", options.time_column),
        )
    })?;
    // Every other column is a joint, but for a frame counter.
    let columns: Vec<String> =
        header.iter().enumerate().filter(|&(k, h)| k != time && h != "frame").map(|(_, h)| h.clone()).collect();
    let map = options.joints.resolve(&columns).map_err(|m| ImportError::input(path, Some(1), m))?;
    let column_of: Vec<usize> =
        header.iter().enumerate().filter(|&(k, h)| k != time && h != "frame").map(|(k, _)| k).collect();
    let to_radians = options.angle_unit.to_radians();
    let mut readings = Readings::new(map.joints().len());
    let mut row = csv::StringRecord::new();
    let mut positions = Vec::with_capacity(columns.len());
    loop {
        let line = reader.position().line();
        match reader.read_record(&mut row) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(ImportError::input(path, Some(line), e.to_string())),
        }
        let cell = |k: usize| -> Result<f64> {
            let text = &row[k];
            match text.parse::<f64>() {
                Ok(value) if value.is_finite() => Ok(value),
                _ => Err(ImportError::input(
                    path,
                    Some(line),
                    format!("column `{}`: `{text}` is not a finite number", header[k]),
                )),
            }
        };
        let seconds = cell(time)?;
        positions.clear();
        for &k in &column_of {
            positions.push(cell(k)? * to_radians);
        }
        match map.pick(&columns, &positions).map_err(|m| ImportError::input(path, Some(line), m))? {
            Picked::Positions(picked) => readings.push(seconds_to_ns(seconds), &picked),
            Picked::Unrelated => unreachable!("a log's rows have every column"),
        }
    }
    let readings = readings.finish().map_err(|m| ImportError::input(path, None, m))?;
    if readings.is_empty() {
        return Err(ImportError::input(path, None, "no readings"));
    }
    Ok((map, readings))
}

/// The masks' times from a `frame,time_s` CSV, one per mask.
///
/// # Errors
/// A missing column, a frame out of order, a time that is not finite, or a count other than
/// the masks', naming the file and line or the mask without a time.
pub fn read_frame_times(path: &Path, masks: &[PathBuf]) -> Result<Vec<i64>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| ImportError::input(path, None, e.to_string()))?;
    let header = reader.headers().map_err(|e| ImportError::input(path, Some(1), e.to_string()))?.clone();
    let (Some(frame), Some(time)) =
        (header.iter().position(|h| h == "frame"), header.iter().position(|h| h == "time_s"))
    else {
        return Err(ImportError::input(path, Some(1), "the header needs `frame` and `time_s`"));
    };
    let mut times = Vec::with_capacity(masks.len());
    let mut row = csv::StringRecord::new();
    loop {
        let line = reader.position().line();
        match reader.read_record(&mut row) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(ImportError::input(path, Some(line), e.to_string())),
        }
        if row[frame].parse::<usize>().ok() != Some(times.len()) {
            return Err(ImportError::input(
                path,
                Some(line),
                format!("frame `{}`: expected {}", &row[frame], times.len()),
            ));
        }
        if times.len() == masks.len() {
            return Err(ImportError::input(
                path,
                Some(line),
                format!("a time for frame {} but the folder has {} masks", times.len(), masks.len()),
            ));
        }
        match row[time].parse::<f64>() {
            Ok(seconds) if seconds.is_finite() => times.push(seconds_to_ns(seconds)),
            _ => {
                return Err(ImportError::input(
                    path,
                    Some(line),
                    format!("time_s `{}` is not a finite number", &row[time]),
                ));
            }
        }
    }
    if let Some(mask) = masks.get(times.len()) {
        return Err(ImportError::input(
            mask,
            None,
            format!("no time for this mask in {} ({} rows)", path.display(), times.len()),
        ));
    }
    if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
        return Err(ImportError::input(path, Some(k as u64 + 3), "times must increase from frame to frame"));
    }
    Ok(times)
}

fn seconds_to_ns(seconds: f64) -> i64 {
    (seconds * 1e9).round() as i64
}

/// One run's inputs, read.
struct Recording {
    masks: Vec<PathBuf>,
    stamps_ns: Vec<i64>,
    map: JointMap,
    readings: Readings,
    size: (usize, usize),
    source: String,
}

/// Imports the runs of `list` (each a mask folder and a controller log) into a new dataset at `out`.
///
/// # Errors
/// Bad inputs (see [`tracker_masks`], [`read_controller_log`], [`read_frame_times`]), runs
/// with different joints or mask sizes, a run without frames, or a failed write.
pub fn import_frames(
    list: &RunList,
    options: &FramesImport,
    out: &Path,
    mut progress: impl FnMut(&str),
) -> Result<ImportReport> {
    let mut recordings = Vec::with_capacity(list.runs.len());
    for run in &list.runs {
        let Source::Frames { masks, encoder, frame_times, camera_start_s } = &run.source else {
            return Err(ImportError::runs("run list", format!("run `{}` names a bag: use `vistr import bag`", run.id)));
        };
        progress(&format!("reading {}", masks.display()));
        let files = tracker_masks(masks)?;
        let stamps_ns = match (frame_times, camera_start_s) {
            (Some(times), None) => read_frame_times(times, &files)?,
            (None, Some(start)) => {
                let fps = options.fps.ok_or_else(|| {
                    ImportError::runs("--fps", "timing masks by camera_start_s needs the camera rate")
                })?;
                (0..files.len()).map(|k| seconds_to_ns(start + k as f64 / fps)).collect()
            }
            _ => {
                return Err(ImportError::runs(
                    masks,
                    format!(
                        "run `{}`: time the masks by frame_times (a frame,time_s CSV) or by camera_start_s with --fps",
                        run.id
                    ),
                ));
            }
        };
        let (map, readings) = read_controller_log(encoder, options)?;
        let bytes = std::fs::read(&files[0]).map_err(|e| io_error(&files[0], e))?;
        let size = png_size(&files[0], &bytes)?;
        recordings.push(Recording {
            masks: files,
            stamps_ns,
            map,
            readings,
            size,
            source: masks.display().to_string(),
        });
    }
    let first = &recordings[0];
    for (run, recording) in list.runs.iter().zip(&recordings).skip(1) {
        if recording.map.joints() != first.map.joints() {
            return Err(ImportError::runs(
                &recording.source,
                format!(
                    "run `{}`: joints {:?} differ from the first run's {:?}",
                    run.id,
                    recording.map.joints(),
                    first.map.joints()
                ),
            ));
        }
        if recording.size != first.size {
            return Err(ImportError::input(
                &recording.masks[0],
                None,
                format!(
                    "mask is {} x {}, the first run's are {} x {}",
                    recording.size.0, recording.size.1, first.size.0, first.size.1
                ),
            ));
        }
    }
    let pairings: Vec<Pairing> = list
        .runs
        .iter()
        .zip(&recordings)
        .map(|(run, rec)| {
            pair(&rec.stamps_ns, rec.stamps_ns[0], run.range, &rec.readings, options.max_skew_ns, |k| {
                rec.masks[k].display().to_string()
            })
        })
        .collect();
    for (run, pairing) in list.runs.iter().zip(&pairings) {
        pairing.check_frames(&run.id, options.max_skew_ns).map_err(|m| ImportError::runs(&recordings[0].source, m))?;
    }
    let fps = camera_rate(options.fps, &first.stamps_ns).map_err(|m| ImportError::runs("--fps", m))?;
    let info = dataset_info(
        list,
        first.map.joints(),
        options.angle_unit,
        fps,
        first.size,
        &pairings,
        options.object_ids.clone(),
    );
    let mut writer = DatasetWriter::create(out, info)?;
    let mut reports = Vec::with_capacity(list.runs.len());
    for ((run, pairing), recording) in list.runs.iter().zip(pairings).zip(&recordings) {
        progress(&format!("writing run {} ({} frames)", run.id, pairing.kept.len()));
        let run_info = run
            .run_info(&pairing.times_s)
            .map_err(|m| ImportError::runs("run list", format!("run `{}`: {m}", run.id)))?;
        let left_out = pairing.left_out.clone();
        let mut run_writer = writer.run(run_info)?;
        // With object ids the dataset keeps the tracker's labels (crate::recorded).
        let (height, width) = recording.size;
        let ids = options.object_ids.as_ref();
        let written = match ids {
            None => write_files::<Mask>(&mut run_writer, pairing, &recording.masks, (height, width), ids)?,
            Some(_) => write_files::<LabelMask>(&mut run_writer, pairing, &recording.masks, (height, width), ids)?,
        };
        run_writer.finish()?;
        reports.push(RunReport {
            id: run.id.clone(),
            source: recording.source.clone(),
            frames: written,
            readings: recording.readings.len(),
            unrelated_readings: 0,
            left_out,
        });
    }
    let root = writer.finish()?;
    let report = ImportReport { dataset: root, fps, measured_fps: options.fps.is_none(), runs: reports };
    write_report(&report)?;
    Ok(report)
}

/// Writes a run's frames from its mask files; returns how many were written.
fn write_files<M: crate::recorded::RecordedMask>(
    writer: &mut vistr_data::RunWriter<'_>,
    pairing: crate::assemble::Pairing,
    files: &[PathBuf],
    (height, width): (usize, usize),
    ids: Option<&ObjectIds>,
) -> Result<usize> {
    let mut assembly = RunAssembly::<M>::new(writer, pairing);
    assembly.offer_files(files, height, width, ids)?;
    Ok(assembly.finish()?)
}
