//! Where a dataset's files live, and the listing of a run's mask files.

use std::path::{Path, PathBuf};
use std::time::UNIX_EPOCH;

use crate::error::DataError;

/// The manifest's file name.
pub const MANIFEST_FILE: &str = "dataset.json";
/// The reported stream's file name inside a run folder.
pub const ENCODER_FILE: &str = "encoder.csv";
/// The executed stream's file name inside a run folder.
pub const TRUTH_FILE: &str = "truth.csv";
/// The masks folder inside a run folder.
pub const MASKS_DIR: &str = "masks";
/// Digits in the mask names vistr writes (`000000.png`).
pub const WRITTEN_MASK_DIGITS: usize = 6;

/// The folder of run `id` under `root`.
pub fn run_dir(root: &Path, id: &str) -> PathBuf {
    root.join("runs").join(id)
}

/// One frame's mask file, with the size and modification time the cache checks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaskFile {
    /// Full path.
    pub path: PathBuf,
    /// Size in bytes.
    pub len: u64,
    /// Modification time, nanoseconds since the Unix epoch (0 if unknown).
    pub modified_ns: i64,
}

/// Lists the mask files of `masks_dir`, one per frame in frame order, checking
/// the naming rule and that frames run from 0 without gaps. `rows` is the
/// number of encoder rows, when known, to report missing and extra masks.
pub fn list_masks(masks_dir: &Path, rows: Option<usize>) -> Result<Vec<MaskFile>, Vec<DataError>> {
    let entries = std::fs::read_dir(masks_dir).map_err(|e| vec![DataError::io(masks_dir, e)])?;
    let mut candidates: Vec<(usize, u64, PathBuf)> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| vec![DataError::io(masks_dir, e)])?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(digits) = name.strip_suffix(".png") else { continue };
        // Other files (SAM-Track's `*_new.png`, notes) are ignored by the format.
        if digits.len() < 5 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Ok(number) = digits.parse::<u64>() else {
            return Err(vec![DataError::Mask { path: entry.path(), message: "frame number too large".into() }]);
        };
        candidates.push((digits.len(), number, entry.path()));
    }
    candidates.sort();

    // The width most files use is the run's; name every file that differs.
    let mut widths: Vec<(usize, usize)> = Vec::new();
    for (digits, _, _) in &candidates {
        match widths.iter_mut().find(|(d, _)| d == digits) {
            Some((_, count)) => *count += 1,
            None => widths.push((*digits, 1)),
        }
    }
    let digits = widths.iter().max_by_key(|(d, count)| (*count, *d)).map_or(WRITTEN_MASK_DIGITS, |(d, _)| *d);
    let mut errors: Vec<DataError> = candidates
        .iter()
        .filter(|(d, _, _)| *d != digits)
        .map(|(d, _, path)| DataError::Mask {
            path: path.clone(),
            message: format!(
                "name has {d} digits but the run's other masks have {digits}: a run's masks share one zero-padded width"
            ),
        })
        .collect();
    if !errors.is_empty() {
        return Err(errors);
    }
    let mut numbered = Vec::with_capacity(candidates.len());
    for (_, number, path) in candidates {
        let metadata = std::fs::metadata(&path).map_err(|e| vec![DataError::io(&path, e)])?;
        let modified_ns =
            metadata.modified().ok().and_then(|t| t.duration_since(UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos() as i64);
        numbered.push((number, MaskFile { path, len: metadata.len(), modified_ns }));
    }
    let contiguous = numbered.iter().enumerate().all(|(k, (n, _))| *n == k as u64);
    let name_of = |frame: usize| masks_dir.join(format!("{frame:0digits$}.png"));

    if contiguous {
        if let Some(rows) = rows
            && rows != numbered.len()
        {
            return Err(vec![DataError::Run {
                path: masks_dir.to_path_buf(),
                message: format!(
                    "{} masks (frames 0..{}) but {ENCODER_FILE} has {rows} rows: the row count must equal the mask count",
                    numbered.len(),
                    numbered.len() as i64 - 1
                ),
            }]);
        }
        return Ok(numbered.into_iter().map(|(_, file)| file).collect());
    }

    // Name each missing and each extra frame.
    let present: std::collections::HashSet<u64> = numbered.iter().map(|(n, _)| *n).collect();
    let frames = rows.unwrap_or_else(|| numbered.last().map_or(0, |(n, _)| *n as usize + 1));
    for frame in 0..frames {
        if !present.contains(&(frame as u64)) {
            errors.push(DataError::Mask { path: name_of(frame), message: format!("missing mask for frame {frame}") });
        }
    }
    for (number, file) in &numbered {
        if *number as usize >= frames {
            errors.push(DataError::Mask {
                path: file.path.clone(),
                message: format!("extra mask: {ENCODER_FILE} has {frames} rows (frames 0..{})", frames as i64 - 1),
            });
        }
    }
    Err(errors)
}
