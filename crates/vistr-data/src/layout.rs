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
/// number of encoder rows, when known, to report missing and extra masks. Every problem is
/// named by its culprit: the odd-width file, the first file after a gap, the first mask
/// without an encoder row, or `encoder.csv`'s line of the first row without a mask.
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
    let errors: Vec<DataError> = candidates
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
    let errors = numbering_problems(masks_dir, &numbered, digits, rows);
    if errors.is_empty() { Ok(numbered.into_iter().map(|(_, file)| file).collect()) } else { Err(errors) }
}

/// What is wrong with the numbering of a run's masks (sorted by number), each problem named
/// by its culprit file: the first mask after a gap, the first mask without an encoder row,
/// the encoder row (its line) of the first frame after the last mask.
fn numbering_problems(
    masks_dir: &Path,
    numbered: &[(u64, MaskFile)],
    digits: usize,
    rows: Option<usize>,
) -> Vec<DataError> {
    let name = |frame: u64| format!("{frame:0digits$}.png");
    let frames = |first: u64, last: u64| {
        if first == last { format!("frame {first} has") } else { format!("frames {first}..{last} have") }
    };
    let mut errors = Vec::new();
    // Masks past the encoder rows are extra; gaps are looked for among the others only.
    let limit = rows.map_or(u64::MAX, |rows| rows as u64);
    let mut expected = 0u64;
    for (number, file) in numbered.iter().take_while(|(n, _)| *n < limit) {
        if *number > expected {
            let after = if expected == 0 { "the run's start".to_string() } else { name(expected - 1) };
            errors.push(DataError::Mask {
                path: file.path.clone(),
                message: format!(
                    "a gap in the mask numbering: {} no mask (from {after} to this file)",
                    frames(expected, number - 1)
                ),
            });
        }
        expected = number + 1;
    }
    let Some(rows) = rows else { return errors };
    let extra: Vec<&MaskFile> = numbered.iter().filter(|(n, _)| *n >= limit).map(|(_, file)| file).collect();
    if let Some(first) = extra.first() {
        let more = match extra.len() - 1 {
            0 => String::new(),
            1 => ", nor for the 1 mask after it".to_string(),
            n => format!(", nor for the {n} masks after it"),
        };
        errors.push(DataError::Mask {
            path: first.path.clone(),
            message: format!(
                "no {ENCODER_FILE} row for this mask ({ENCODER_FILE} has {rows} rows, frames 0..{}){more}",
                rows as i64 - 1
            ),
        });
    }
    if (expected as usize) < rows {
        let last = match expected {
            0 => format!("{} holds no mask", masks_dir.display()),
            n => format!("the last mask is {}", masks_dir.join(name(n - 1)).display()),
        };
        errors.push(DataError::Csv {
            path: masks_dir.parent().unwrap_or(masks_dir).join(ENCODER_FILE),
            // The header is line 1: frame k is on line k + 2.
            line: expected + 2,
            column: None,
            message: format!("{} no mask: {last}", frames(expected, rows as u64 - 1)),
        });
    }
    errors
}
