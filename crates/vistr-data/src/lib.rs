#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod angles;
mod cache;
mod cleanup;
mod dataset;
mod error;
mod info;
mod labels;
mod layout;
mod manifest;
mod mask;
mod matrix;
pub mod model_file;
mod morphology;
mod object_ids;
mod png_io;
mod stream;
mod writer;

pub use angles::{
    AngleRow, AngleRowError, AngleStream, Angles, check_angle_header, parse_angle_csv, parse_angle_row, read_angle_csv,
};
pub use cache::{CacheLocation, CacheState};
pub use cleanup::{EvenMedianWindow, MaskCleaner, MaskCleanup};
pub use dataset::{Dataset, OpenOptions, Run};
pub use error::{DataError, Result};
pub use info::{
    AngleUnit, Attack, AttackKind, DatasetInfo, Fault, FaultKind, FrameGap, RunInfo, RunKind, Split, TrackerLossMode,
};
pub use labels::{LabelMask, sam_track_palette};
pub use layout::{ENCODER_FILE, MANIFEST_FILE, MASKS_DIR, MaskFile, TRUTH_FILE, list_masks};
pub use manifest::{FORMAT_NAME, FORMAT_VERSION, Manifest, manifest_json, parse_manifest};
pub use mask::{Mask, MaskWordsError};
pub use matrix::StoredMatrix;
pub use morphology::temporal_median;
pub use object_ids::{ObjectIds, ObjectIdsError};
pub use png_io::{
    decode_label_png, decode_mask_png, decode_mask_png_labels, encode_label_png, encode_mask_png, read_mask_png,
    read_mask_png_labels,
};
pub use stream::MaskStream;
pub use writer::{DatasetWriter, Frame, MaskImage, RunWriter};
