//! Opening a dataset: the manifest, each run's streams and mask listing,
//! validated against each other, with every problem reported.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::angles::{Angles, read_angle_csv};
use crate::cache::{CacheKey, CacheLocation, CacheReader, CacheState, cache_path};
use crate::error::{DataError, Result};
use crate::info::{DatasetInfo, RunInfo};
use crate::layout::{ENCODER_FILE, MANIFEST_FILE, MASKS_DIR, MaskFile, TRUTH_FILE, list_masks, run_dir};
use crate::manifest::{Manifest, parse_manifest};
use crate::mask::Mask;
use crate::object_ids::ObjectIds;
use crate::png_io::read_mask_png_labels;
use crate::stream::MaskStream;

/// How to open a dataset.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// Where the packed mask cache lives.
    pub cache: CacheLocation,
}

/// An opened, validated dataset: manifest, angle streams and mask listings
/// are in memory; masks are read on demand.
#[derive(Debug)]
pub struct Dataset {
    root: PathBuf,
    info: DatasetInfo,
    runs: Vec<Run>,
}

/// One run: its manifest entry, timestamps, reported (and true) angles in
/// radians, and its mask files.
#[derive(Debug)]
pub struct Run {
    info: RunInfo,
    dir: PathBuf,
    times: Vec<f64>,
    reported: Angles,
    truth: Option<Angles>,
    masks: Vec<MaskFile>,
    height: usize,
    width: usize,
    object_ids: Option<ObjectIds>,
    cache_path: Option<PathBuf>,
}

impl Dataset {
    /// Opens the dataset at `root` with the default cache beside it.
    ///
    /// # Errors
    /// The first problem found; use [`Dataset::load`] for all of them.
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        Self::load(root, &OpenOptions::default()).map_err(|mut errors| errors.swap_remove(0))
    }

    /// Opens the dataset at `root`, returning every problem found in the
    /// manifest, the CSV files and the mask listings (mask pixels are only
    /// read by [`Dataset::verify_masks`] or when streamed).
    ///
    /// # Errors
    /// A non-empty list of problems, each naming its file (and line).
    pub fn load(root: impl AsRef<Path>, options: &OpenOptions) -> Result<Self, Vec<DataError>> {
        let root = root.as_ref().to_path_buf();
        let manifest_path = root.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&manifest_path).map_err(|e| vec![DataError::io(&manifest_path, e)])?;
        let Manifest { info, runs } = parse_manifest(&manifest_path, &text)?;
        let cache_folder = match &options.cache {
            CacheLocation::BesideDataset => Some(root.join(".vistr-cache")),
            CacheLocation::Folder(folder) => Some(folder.clone()),
            CacheLocation::Off => None,
        };

        let loaded: Vec<Result<Run, Vec<DataError>>> = runs
            .into_par_iter()
            .enumerate()
            .map(|(index, run)| load_run(&root, &manifest_path, index, run, &info, cache_folder.as_deref()))
            .collect();
        let mut errors = Vec::new();
        let mut runs = Vec::new();
        for run in loaded {
            match run {
                Ok(run) => runs.push(run),
                Err(e) => errors.extend(e),
            }
        }
        if errors.is_empty() { Ok(Self { root, info, runs }) } else { Err(errors) }
    }

    /// Decodes every mask of every run (warming the cache), returning the
    /// problems found: unreadable PNGs and masks of the wrong size.
    pub fn verify_masks(&self) -> Vec<DataError> {
        self.verify_masks_with(|| {})
    }

    /// As [`Dataset::verify_masks`], calling `on_frame` after each frame (for progress bars).
    pub fn verify_masks_with(&self, mut on_frame: impl FnMut()) -> Vec<DataError> {
        let mut errors = Vec::new();
        for run in &self.runs {
            for mask in run.masks() {
                if let Err(error) = mask {
                    errors.push(error);
                }
                on_frame();
            }
        }
        errors
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Dataset-wide facts.
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// All runs, in manifest order.
    pub fn runs(&self) -> &[Run] {
        &self.runs
    }

    /// The run with this id.
    pub fn run(&self, id: &str) -> Option<&Run> {
        self.runs.iter().find(|r| r.info.id == id)
    }

    /// The nominal runs usable for fitting.
    pub fn fit_runs(&self) -> impl Iterator<Item = &Run> {
        self.runs.iter().filter(|r| r.info.is_fit())
    }
}

fn load_run(
    root: &Path,
    manifest_path: &Path,
    index: usize,
    info: RunInfo,
    dataset: &DatasetInfo,
    cache_folder: Option<&Path>,
) -> Result<Run, Vec<DataError>> {
    let dir = run_dir(root, &info.id);
    if !dir.is_dir() {
        return Err(vec![DataError::Run {
            path: dir,
            message: format!("run folder of \"{}\" (runs[{index}] in {MANIFEST_FILE}) does not exist", info.id),
        }]);
    }
    let to_radians = dataset.angle_unit.to_radians();
    let mut errors = Vec::new();
    let encoder =
        read_angle_csv(&dir.join(ENCODER_FILE), &dataset.joints, to_radians).map_err(|e| errors.extend(e)).ok();
    let truth_path = dir.join(TRUTH_FILE);
    let truth = if truth_path.exists() {
        read_angle_csv(&truth_path, &dataset.joints, to_radians).map_err(|e| errors.extend(e)).ok()
    } else {
        None
    };
    let rows = encoder.as_ref().map(|e| e.times.len());
    let masks = list_masks(&dir.join(MASKS_DIR), rows).map_err(|e| errors.extend(e)).ok();

    if let (Some(encoder), Some(truth)) = (&encoder, &truth)
        && truth.times.len() != encoder.times.len()
    {
        errors.push(DataError::Run {
            path: truth_path.clone(),
            message: format!("{} rows but {ENCODER_FILE} has {}", truth.times.len(), encoder.times.len()),
        });
    }
    if let (Some(attack), Some(rows)) = (info.attack(), rows)
        && attack.onset_frame >= rows
    {
        errors.push(DataError::ManifestField {
            path: manifest_path.to_path_buf(),
            field: format!("runs[{index}].attack.onset_frame"),
            message: format!(
                "onset frame {} is outside run \"{}\", which has {rows} frames (0..{})",
                attack.onset_frame,
                info.id,
                rows - 1
            ),
        });
    }
    if let (Some(fault), Some(rows)) = (info.fault(), rows) {
        for (key, message) in fault.problems_in_run(&info.id, rows) {
            errors.push(DataError::ManifestField {
                path: manifest_path.to_path_buf(),
                field: format!("runs[{index}].fault.{key}"),
                message,
            });
        }
    }
    match (encoder, masks) {
        (Some(encoder), Some(masks)) if errors.is_empty() => Ok(Run {
            cache_path: cache_folder.map(|folder| cache_path(folder, &info.id)),
            info,
            dir,
            times: encoder.times,
            reported: encoder.angles,
            truth: truth.map(|t| t.angles),
            masks,
            height: dataset.height,
            width: dataset.width,
            object_ids: dataset.object_ids.clone(),
        }),
        _ => Err(errors),
    }
}

impl Run {
    /// The manifest entry.
    pub fn info(&self) -> &RunInfo {
        &self.info
    }

    /// The run id.
    pub fn id(&self) -> &str {
        &self.info.id
    }

    /// The run folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether the run has no frames (never true for a loaded run).
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Each frame's `time_s`.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The angles the controller reported, in radians.
    pub fn reported(&self) -> &Angles {
        &self.reported
    }

    /// The angles actually executed, in radians, where known (simulators).
    pub fn truth(&self) -> Option<&Angles> {
        self.truth.as_ref()
    }

    /// The mask files, one per frame.
    pub fn mask_files(&self) -> &[MaskFile] {
        &self.masks
    }

    /// The manifest's object ids, which every mask of the run is read with.
    pub fn object_ids(&self) -> Option<&ObjectIds> {
        self.object_ids.as_ref()
    }

    fn cache_key(&self) -> CacheKey<'_> {
        CacheKey { files: &self.masks, height: self.height, width: self.width, ids: self.object_ids.as_ref() }
    }

    /// Streams the masks in frame order, holding a bounded number at a time, read with the
    /// manifest's object ids. Reads the packed cache when it is fresh (written from the same
    /// files under the same ids); otherwise decodes the PNGs in parallel and writes the cache
    /// once every frame decoded cleanly.
    pub fn masks(&self) -> MaskStream<'_> {
        MaskStream::new(self.cache_key(), self.cache_path.clone())
    }

    /// All masks of the run in memory (about 38 KB a frame at 480 x 640).
    ///
    /// # Errors
    /// The first unreadable or wrongly sized mask.
    pub fn load_masks(&self) -> Result<Vec<Mask>> {
        self.masks().collect()
    }

    /// The mask of one frame, decoded from its PNG with the manifest's object ids.
    ///
    /// # Panics
    /// If `frame >= len()`.
    #[track_caller]
    pub fn mask(&self, frame: usize) -> Result<Mask> {
        read_mask_png_labels(&self.masks[frame].path, self.height, self.width, self.object_ids.as_ref())
    }

    /// Whether this run's mask cache is fresh, stale, missing or off.
    pub fn cache_state(&self) -> CacheState {
        match &self.cache_path {
            None => CacheState::Off,
            Some(path) => CacheReader::state(path, self.cache_key()),
        }
    }
}
