//! Writing a dataset in the interchange format. The whole dataset is written
//! into a temporary sibling folder and renamed into place by
//! [`DatasetWriter::finish`], so a crash or an error never leaves a
//! half-written dataset where a reader would find it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::angles::{format_angle_row, header_row};
use crate::error::{DataError, Result};
use crate::info::{DatasetInfo, RunInfo};
use crate::labels::LabelMask;
use crate::layout::{ENCODER_FILE, MANIFEST_FILE, MASKS_DIR, TRUTH_FILE, WRITTEN_MASK_DIGITS, run_dir};
use crate::manifest::{Manifest, is_valid_run_id, manifest_json};
use crate::mask::Mask;
use crate::png_io::{encode_label_png, encode_mask_png};

/// A frame's mask image, as the writer encodes it: a binary [`Mask`] as a 1-bit grayscale
/// PNG, a [`LabelMask`] as an 8-bit palette PNG whose index is the label (set the
/// manifest's [`DatasetInfo::object_ids`] to say which labels are the robot). Sealed.
pub trait MaskImage: Sync + sealed::Sealed {
    /// (height, width) in pixels.
    fn size(&self) -> (usize, usize);
    /// The PNG file's bytes.
    fn to_png(&self) -> Vec<u8>;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for crate::Mask {}
    impl Sealed for crate::LabelMask {}
}

impl MaskImage for Mask {
    fn size(&self) -> (usize, usize) {
        (self.height(), self.width())
    }

    fn to_png(&self) -> Vec<u8> {
        encode_mask_png(self)
    }
}

impl MaskImage for LabelMask {
    fn size(&self) -> (usize, usize) {
        (self.height(), self.width())
    }

    fn to_png(&self) -> Vec<u8> {
        encode_label_png(self)
    }
}

/// One frame to write: angles in radians, and its mask: a binary [`Mask`] (the default) or a
/// labelled [`LabelMask`].
#[derive(Debug, Clone, PartialEq)]
pub struct Frame<M = Mask> {
    /// Timestamp in seconds from the start of the run.
    pub time_s: f64,
    /// The angles the controller reports (radians).
    pub reported: Vec<f64>,
    /// The angles actually executed (radians), for simulators; all frames of a
    /// run have it or none does.
    pub truth: Option<Vec<f64>>,
    /// The foreground mask, or the labelled mask.
    pub mask: M,
}

/// Writes a dataset; see the module docs for the atomicity guarantee.
#[derive(Debug)]
pub struct DatasetWriter {
    target: PathBuf,
    staging: tempfile::TempDir,
    manifest: Manifest,
}

impl DatasetWriter {
    /// Starts writing a dataset that will appear at `root` when finished.
    ///
    /// # Errors
    /// If `root` exists and is not an empty folder, or its parent is not writable.
    pub fn create(root: impl AsRef<Path>, info: DatasetInfo) -> Result<Self> {
        let target = root.as_ref().to_path_buf();
        if target.exists() {
            let empty = std::fs::read_dir(&target).map_err(|e| DataError::io(&target, e))?.next().is_none();
            if !empty {
                return Err(DataError::Run {
                    path: target,
                    message: "already exists and is not empty: refusing to overwrite a dataset".into(),
                });
            }
        }
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| DataError::io(&parent, e))?;
        let name = target.file_name().map_or_else(|| "dataset".into(), |n| n.to_string_lossy().into_owned());
        let staging = tempfile::Builder::new()
            .prefix(&format!(".{name}.partial-"))
            .tempdir_in(&parent)
            .map_err(|e| DataError::io(&parent, e))?;
        Ok(Self { target, staging, manifest: Manifest { info, runs: Vec::new() } })
    }

    /// The dataset facts being written.
    pub fn info(&self) -> &DatasetInfo {
        &self.manifest.info
    }

    /// Starts a run; write its frames, then call [`RunWriter::finish`].
    ///
    /// # Errors
    /// A duplicate or unusable run id, or a folder that cannot be made.
    pub fn run(&mut self, info: RunInfo) -> Result<RunWriter<'_>> {
        let dir = run_dir(self.staging.path(), &info.id);
        if !is_valid_run_id(&info.id) || self.manifest.runs.iter().any(|r| r.id == info.id) {
            return Err(DataError::Run {
                path: dir,
                message: format!("run id \"{}\" is a duplicate or not a usable folder name", info.id),
            });
        }
        let masks_dir = dir.join(MASKS_DIR);
        std::fs::create_dir_all(&masks_dir).map_err(|e| DataError::io(&masks_dir, e))?;
        let encoder_path = dir.join(ENCODER_FILE);
        let mut encoder = BufWriter::new(File::create(&encoder_path).map_err(|e| DataError::io(&encoder_path, e))?);
        encoder
            .write_all(header_row(&self.manifest.info.joints).as_bytes())
            .map_err(|e| DataError::io(&encoder_path, e))?;
        Ok(RunWriter {
            dataset: self,
            info,
            dir,
            encoder,
            truth: None,
            frames: 0,
            rows: String::new(),
            truth_rows: String::new(),
        })
    }

    /// Writes the manifest and renames the dataset into place.
    ///
    /// # Errors
    /// An attack onset outside its run, or a failed write or rename.
    pub fn finish(self) -> Result<PathBuf> {
        let manifest_path = self.staging.path().join(MANIFEST_FILE);
        std::fs::write(&manifest_path, manifest_json(&self.manifest)).map_err(|e| DataError::io(&manifest_path, e))?;
        if self.target.exists() {
            // Only an empty folder can be here (checked in `create`).
            std::fs::remove_dir(&self.target).map_err(|e| DataError::io(&self.target, e))?;
        }
        let staged = self.staging.keep();
        std::fs::rename(&staged, &self.target).map_err(|e| DataError::io(&self.target, e))?;
        Ok(self.target)
    }
}

/// Writes one run's frames; see [`DatasetWriter::run`].
#[derive(Debug)]
pub struct RunWriter<'a> {
    dataset: &'a mut DatasetWriter,
    info: RunInfo,
    dir: PathBuf,
    encoder: BufWriter<File>,
    truth: Option<BufWriter<File>>,
    frames: usize,
    rows: String,
    truth_rows: String,
}

impl RunWriter<'_> {
    /// Appends frames: masks are encoded in parallel, as 1-bit PNGs (a [`Mask`]) or 8-bit
    /// palette PNGs (a [`LabelMask`]).
    ///
    /// # Errors
    /// A frame whose mask size, joint count or angles do not fit the dataset,
    /// truth given for some frames only, or a failed write.
    pub fn write_frames<M: MaskImage>(&mut self, frames: &[Frame<M>]) -> Result<()> {
        let info = &self.dataset.manifest.info;
        let from_radians = 1.0 / info.angle_unit.to_radians();
        let has_truth = self.frames == 0 && frames.first().is_some_and(|f| f.truth.is_some()) || self.truth.is_some();
        for (offset, frame) in frames.iter().enumerate() {
            let number = self.frames + offset;
            let invalid = |message: String| DataError::InvalidFrame { path: self.dir.clone(), frame: number, message };
            let (height, width) = frame.mask.size();
            if (height, width) != (info.height, info.width) {
                return Err(invalid(format!(
                    "mask is {height} x {width}, the dataset is {} x {}",
                    info.height, info.width
                )));
            }
            for (name, angles) in [("reported", Some(&frame.reported)), ("truth", frame.truth.as_ref())] {
                if let Some(angles) = angles
                    && (angles.len() != info.joints.len() || angles.iter().any(|a| !a.is_finite()))
                {
                    return Err(invalid(format!(
                        "{name} angles must be {} finite values, got {angles:?}",
                        info.joints.len()
                    )));
                }
            }
            if frame.truth.is_some() != has_truth {
                return Err(invalid("truth angles must be given for every frame of a run or for none".into()));
            }
            if !frame.time_s.is_finite() {
                return Err(invalid(format!("time {} is not finite", frame.time_s)));
            }
        }
        if self.frames + frames.len() > 10usize.pow(WRITTEN_MASK_DIGITS as u32) {
            return Err(DataError::InvalidFrame {
                path: self.dir.clone(),
                frame: self.frames,
                message: "a run holds at most 1,000,000 frames".into(),
            });
        }
        if has_truth && self.truth.is_none() {
            let path = self.dir.join(TRUTH_FILE);
            let mut file = BufWriter::new(File::create(&path).map_err(|e| DataError::io(&path, e))?);
            file.write_all(header_row(&info.joints).as_bytes()).map_err(|e| DataError::io(&path, e))?;
            self.truth = Some(file);
        }

        let masks_dir = self.dir.join(MASKS_DIR);
        let first = self.frames;
        frames.par_iter().enumerate().try_for_each(|(offset, frame)| {
            let path = masks_dir.join(format!("{:0width$}.png", first + offset, width = WRITTEN_MASK_DIGITS));
            std::fs::write(&path, frame.mask.to_png()).map_err(|e| DataError::io(&path, e))
        })?;

        self.rows.clear();
        self.truth_rows.clear();
        for (offset, frame) in frames.iter().enumerate() {
            format_angle_row(&mut self.rows, first + offset, frame.time_s, &frame.reported, from_radians);
            if let Some(truth) = &frame.truth {
                format_angle_row(&mut self.truth_rows, first + offset, frame.time_s, truth, from_radians);
            }
        }
        let encoder_path = self.dir.join(ENCODER_FILE);
        self.encoder.write_all(self.rows.as_bytes()).map_err(|e| DataError::io(&encoder_path, e))?;
        if let Some(truth) = &mut self.truth {
            truth.write_all(self.truth_rows.as_bytes()).map_err(|e| DataError::io(self.dir.join(TRUTH_FILE), e))?;
        }
        self.frames += frames.len();
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Flushes the run and records it in the manifest.
    ///
    /// # Errors
    /// A run with no frames, an attack onset or a fault span outside the run, or a failed write.
    pub fn finish(mut self) -> Result<()> {
        if self.frames == 0 {
            return Err(DataError::Run { path: self.dir, message: "a run needs at least one frame".into() });
        }
        if let Some(attack) = self.info.attack()
            && attack.onset_frame >= self.frames
        {
            return Err(DataError::Run {
                path: self.dir,
                message: format!(
                    "attack onset frame {} is outside the run's {} frames",
                    attack.onset_frame, self.frames
                ),
            });
        }
        if let Some(fault) = self.info.fault()
            && let Some((key, message)) = fault.problems_in_run(&self.info.id, self.frames).into_iter().next()
        {
            return Err(DataError::Run { path: self.dir, message: format!("fault.{key}: {message}") });
        }
        let encoder_path = self.dir.join(ENCODER_FILE);
        self.encoder.flush().map_err(|e| DataError::io(&encoder_path, e))?;
        if let Some(truth) = &mut self.truth {
            truth.flush().map_err(|e| DataError::io(self.dir.join(TRUTH_FILE), e))?;
        }
        self.dataset.manifest.runs.push(self.info);
        Ok(())
    }
}
