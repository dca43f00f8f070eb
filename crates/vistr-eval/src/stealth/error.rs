//! Why the attacker's search cannot go on: data it cannot use, or the detector failing
//! under it.

use thiserror::Error;
use vistr_detect::{DetectError, FitDataError};

/// What can go wrong in the search for silent false data.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum StealthError {
    /// The search was given data it cannot use.
    #[error("{}{problem}", if run.is_empty() { String::new() } else { format!("{run}: ") })]
    Attack {
        /// The run (empty where none is concerned).
        run: String,
        /// What is wrong.
        problem: AttackProblem,
    },
    /// The detector failed: a stream, or one of its fitted parts.
    #[error(transparent)]
    Detect(#[from] DetectError),
}

impl From<FitDataError> for StealthError {
    fn from(error: FitDataError) -> Self {
        Self::Detect(error.into())
    }
}

impl From<vistr_data::DataError> for StealthError {
    /// A recording's mask that does not read.
    fn from(error: vistr_data::DataError) -> Self {
        Self::Detect(error.into())
    }
}

/// `Result` with [`StealthError`].
pub type Result<T> = std::result::Result<T, StealthError>;

/// Why the attacker's search cannot use a run.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum AttackProblem {
    /// Timestamps, reported and true angles of different lengths.
    #[error("{frames} timestamps, but {reported} reported and {truth} true angles for {joints} joints")]
    Lengths {
        /// Timestamps.
        frames: usize,
        /// Reported angle values.
        reported: usize,
        /// True angle values.
        truth: usize,
        /// The detector's joints.
        joints: usize,
    },
    /// False data for another number of frames than the stretch attacked.
    #[error("false data for {frames} frames of {joints} joints, the stretch has {stretch}")]
    FalseDataLength {
        /// Frames of false data.
        frames: usize,
        /// The detector's joints.
        joints: usize,
        /// Frames in the stretch.
        stretch: usize,
    },
    /// The false data changes whether a frame is tested at all.
    #[error("frame {frame} is tested with the false data and not without, or the reverse")]
    TestedDiffers {
        /// The frame.
        frame: usize,
    },
    /// More masks than timestamps.
    #[error("more masks than its {frames} frames")]
    MoreMasks {
        /// Its frames.
        frames: usize,
    },
    /// Fewer masks than timestamps.
    #[error("{masks} masks for {frames} frames")]
    FewerMasks {
        /// Masks read.
        masks: usize,
        /// Its frames.
        frames: usize,
    },
    /// A stretch outside the recording, or empty.
    #[error("stretch {start}..{end} outside its {frames} frames")]
    StretchOutside {
        /// First frame.
        start: usize,
        /// One past the last.
        end: usize,
        /// The recording's frames.
        frames: usize,
    },
    /// A stretch past the frame where the search stops standing in for the detector.
    #[error("stretch {start}..{end} ends after the search stops standing in for the detector ({departure})")]
    StretchPastExact {
        /// First frame.
        start: usize,
        /// One past the last.
        end: usize,
        /// Why the stand-in stops.
        departure: String,
    },
    /// A stretch of a recording that is not there.
    #[error("stretch of recording {index} of {recordings}")]
    NoSuchRecording {
        /// The recording asked for.
        index: usize,
        /// Recordings given.
        recordings: usize,
    },
    /// A shape of false data that does not fit the detector's joints.
    #[error("the shape {shape} does not fit {joints} joints")]
    Shape {
        /// The shape, in words.
        shape: String,
        /// The detector's joints.
        joints: usize,
    },
}
