//! What the manifest says about a dataset and its runs.

use serde_json::{Map, Value};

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
}

impl RunInfo {
    /// Whether this run may be used for fitting (a nominal `fit` run).
    pub fn is_fit(&self) -> bool {
        matches!(self.kind, RunKind::Nominal { split: Split::Fit })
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
