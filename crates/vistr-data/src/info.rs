//! What the manifest says about a dataset and its runs.

use serde_json::{Map, Value};

use crate::object_ids::ObjectIds;

/// Dataset-wide facts from `dataset.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetInfo {
    /// Robot model, e.g. `"yaskawa-gp8"`.
    pub robot: String,
    /// Joint names in the column order of `encoder.csv`; `J = joints.len()`.
    pub joints: Vec<String>,
    /// Unit of the angles on disk (in memory they are always radians).
    pub angle_unit: AngleUnit,
    /// Frames per second of both streams.
    pub fps: f64,
    /// Mask height in pixels.
    pub height: usize,
    /// Mask width in pixels.
    pub width: usize,
    /// Nominal number of frames `T` of one cycle.
    pub cycle_length: usize,
    /// Which mask labels are the robot (the optional `object_ids` key): `None` is the
    /// format's rule, any non-zero pixel; with ids, a pixel whose palette index or gray level
    /// is one of them.
    pub object_ids: Option<ObjectIds>,
}

impl DatasetInfo {
    /// Number of joints `J`.
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }
}

/// Unit of the angles in `encoder.csv` and `truth.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnit {
    /// Degrees (`"deg"`).
    Deg,
    /// Radians (`"rad"`).
    Rad,
}

impl AngleUnit {
    /// Radians per unit.
    pub fn to_radians(self) -> f64 {
        match self {
            Self::Deg => std::f64::consts::PI / 180.0,
            Self::Rad => 1.0,
        }
    }

    /// The unit spelt as the manifest spells it (`deg` or `rad`), `None` for anything else.
    pub fn parse(text: &str) -> Option<Self> {
        [Self::Deg, Self::Rad].into_iter().find(|unit| unit.as_str() == text)
    }

    /// The manifest's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Deg => "deg",
            Self::Rad => "rad",
        }
    }
}

/// One run's entry in the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// The run id, also its folder name under `runs/`.
    pub id: String,
    /// Nominal or attacked.
    pub kind: RunKind,
    /// Number of back-to-back cycles the run holds.
    pub cycles: usize,
    /// A camera-side fault during the run (the optional `fault` key), if any.
    pub fault: Option<Fault>,
}

impl RunInfo {
    /// Whether this run may be used for fitting: a nominal `fit` run without a fault (a fault
    /// corrupts what the camera saw, so a faulted run is never fitted on, whatever its split).
    pub fn is_fit(&self) -> bool {
        matches!(self.kind, RunKind::Nominal { split: Split::Fit }) && self.fault.is_none()
    }

    /// The camera-side fault, if the run records one.
    pub fn fault(&self) -> Option<&Fault> {
        self.fault.as_ref()
    }

    /// The attack, for attack runs.
    pub fn attack(&self) -> Option<&Attack> {
        match &self.kind {
            RunKind::Attack(attack) => Some(attack),
            RunKind::Nominal { .. } => None,
        }
    }
}

/// Whether a run is attack-free.
#[derive(Debug, Clone, PartialEq)]
pub enum RunKind {
    /// Attack-free, for fitting or held out.
    Nominal {
        /// What the run may be used for.
        split: Split,
    },
    /// The reported stream is replayed or falsified from `onset_frame` on.
    Attack(Attack),
}

/// What a nominal run may be used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// Usable for fitting (the default).
    Fit,
    /// Kept out of fitting, to measure false alarms on unseen clean data.
    Holdout,
}

impl Split {
    /// The manifest's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fit => "fit",
            Self::Holdout => "holdout",
        }
    }
}

/// An attack run's description.
#[derive(Debug, Clone, PartialEq)]
pub struct Attack {
    /// Replay, injection, or a type this version does not know.
    pub kind: AttackKind,
    /// Size of the physical deviation, when given.
    pub severity_cm: Option<f64>,
    /// First attacked frame (0-based, within the run).
    pub onset_frame: usize,
    /// The attack object's other keys, kept as they are.
    pub extra: Map<String, Value>,
}

/// The `attack.type` field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AttackKind {
    /// Reported angles replay an earlier nominal cycle while the arm is perturbed.
    Replay,
    /// Additive false data on the reported angles.
    Injection,
    /// A type this version of the format does not define, kept verbatim.
    Other(String),
}

impl AttackKind {
    /// The manifest's spelling.
    pub fn as_str(&self) -> &str {
        match self {
            Self::Replay => "replay",
            Self::Injection => "injection",
            Self::Other(name) => name,
        }
    }
}

/// A camera-side fault recorded in a run (the optional `fault` key of a run entry): what the
/// controller reports is untouched, what the camera saw (or when it saw it) is not. A run may
/// carry both an attack and a fault.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// What went wrong.
    pub kind: FaultKind,
    /// First affected frame (0-based, within the run, in recorded frame numbers).
    pub onset_frame: usize,
    /// One past the last affected frame (exclusive; the run's length for a fault that lasts
    /// to its end).
    pub end_frame: usize,
    /// The fault object's other keys (such as `shift_px`, `rotation_deg`, `occluder`), kept as
    /// they are.
    pub extra: Map<String, Value>,
}

impl Fault {
    /// Whether frame `frame` (recorded numbering) lies in the fault's span.
    pub fn contains(&self, frame: usize) -> bool {
        (self.onset_frame..self.end_frame).contains(&frame)
    }

    /// What does not fit a run of `frames` frames, as (key within the fault object, message):
    /// an onset or end outside the run, a gap with no recorded frame after it.
    pub(crate) fn problems_in_run(&self, id: &str, frames: usize) -> Vec<(String, String)> {
        let mut out = Vec::new();
        if self.onset_frame >= frames {
            out.push((
                "onset_frame".to_string(),
                format!("onset frame {} is outside run \"{id}\", which has {frames} frames", self.onset_frame),
            ));
        }
        if self.end_frame > frames {
            out.push((
                "end_frame".to_string(),
                format!(
                    "end frame {} (exclusive) is past the end of run \"{id}\", which has {frames} frames",
                    self.end_frame
                ),
            ));
        }
        if let FaultKind::DroppedFrames { gaps } = &self.kind {
            for (k, gap) in gaps.iter().enumerate() {
                if gap.after_frame + 1 >= frames {
                    out.push((
                        format!("gaps[{k}]"),
                        format!(
                            "a gap after frame {} needs a recorded frame after it, and run \"{id}\" has {frames} frames",
                            gap.after_frame
                        ),
                    ));
                }
            }
        }
        out
    }
}

/// The `fault.type` field, with the keys a type requires.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FaultKind {
    /// The camera was knocked: the image is shifted and/or rotated from the onset on.
    Bump,
    /// An object passed between the camera and the robot.
    Occlusion,
    /// The segmentation tracker lost the robot.
    TrackerLoss {
        /// What the tracker wrote meanwhile.
        mode: TrackerLossMode,
    },
    /// Frames are missing from the recording (masks and encoder rows alike; `time_s` jumps).
    DroppedFrames {
        /// The gaps, in increasing order.
        gaps: Vec<FrameGap>,
    },
}

impl FaultKind {
    /// The manifest's spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Bump => "bump",
            Self::Occlusion => "occlusion",
            Self::TrackerLoss { .. } => "tracker_loss",
            Self::DroppedFrames { .. } => "dropped_frames",
        }
    }
}

/// What a tracker that lost the robot writes (`fault.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerLossMode {
    /// Empty masks.
    Empty,
    /// Masks of something else: blobs elsewhere in the image.
    Garbage,
}

impl TrackerLossMode {
    /// The manifest's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Empty => "empty",
            Self::Garbage => "garbage",
        }
    }
}

/// One gap of a `dropped_frames` fault (`[after_frame, missing]` in the manifest).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameGap {
    /// The last recorded frame before the gap (recorded numbering).
    pub after_frame: usize,
    /// How many camera frames are missing after it (at least 1).
    pub missing: usize,
}
