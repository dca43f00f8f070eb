//! What goes into a detector stream per frame and what comes out.

use std::fmt;

use vistr_data::{Mask, ObjectIds};

/// One frame of a live cell: the tracker's mask, the controller's reported
/// angles and the frame's timestamp.
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    /// The foreground mask of the robot.
    pub mask: &'a Mask,
    /// The reported joint angles, radians, in the model's joint order.
    pub reported: &'a [f64],
    /// Seconds since any fixed origin; must increase from frame to frame.
    pub time_s: f64,
}

/// Why a frame could not be tested. No alarm decision is made on it.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Degradation {
    /// The mask has no foreground pixel (the tracker lost the robot and wrote nothing).
    EmptyMask,
    /// None of the robot's object ids is in the labelled mask (the tracker lost the robot's
    /// objects, or labels them otherwise): the robot's mask is empty, whatever else the image
    /// shows. Reported instead of [`Degradation::EmptyMask`] by a model fitted on masks with
    /// object ids ([`crate::ModelInfo::object_ids`]).
    ObjectsAbsent {
        /// The robot's object ids.
        ids: ObjectIds,
    },
    /// Most of the mask's foreground lies outside the envelope of the fit runs' masks: the
    /// tracker lost the robot and latched onto something else.
    TrackerLost {
        /// Foreground pixels of this mask.
        pixels: u64,
        /// Those outside the envelope.
        outside: u64,
    },
    /// Part of the robot is hidden, or something else is merged with it: the static region
    /// (base and turret) is partly missing, or the foreground count is far outside what the
    /// fit frames had at this phase.
    Occluded {
        /// The share of the static region present (at the best camera shift).
        static_present: f64,
        /// Foreground pixels of this mask.
        pixels: u64,
        /// The plausible count at this phase, when it was the count that was off.
        range: Option<(u64, u64)>,
        /// Whether the frame only follows an occluded frame closely (the occluder may still
        /// hide less than the thresholds see).
        trailing: bool,
    },
    /// The camera's image moved since the fit (a bumped camera): the frame is not tested
    /// until the move is re-registered, or at all if no shift explains it.
    CameraMoved {
        /// The shift (columns, rows) the masks were registered with.
        registered: (i32, i32),
        /// The shift this frame's mask matched best, `None` if none within the search
        /// explains it (the camera needs a refit).
        seen: Option<(i32, i32)>,
    },
    /// The mask's foreground is far outside what the nominal runs had.
    ImplausibleMask {
        /// Foreground pixels of this mask.
        pixels: u64,
        /// The plausible range.
        range: (u64, u64),
    },
    /// The mask is not the size the model was fitted on.
    MaskSize {
        /// This mask's (height, width).
        got: (usize, usize),
        /// The model's.
        expected: (usize, usize),
    },
    /// The number of reported angles is not `J`.
    AngleCount {
        /// Values given.
        got: usize,
        /// `J`.
        expected: usize,
    },
    /// A reported angle is NaN or infinite.
    NonFiniteAngle {
        /// Its joint (0-based).
        joint: usize,
    },
    /// The timestamp is not finite or does not increase.
    BadTimestamp {
        /// The previous frame's time.
        previous: f64,
        /// This frame's.
        time_s: f64,
    },
    /// Frames were lost before this one (the timestamp jumped).
    TimestampGap {
        /// Frames missing before this one.
        missing: u64,
    },
    /// The residual model cannot score this phase (should not happen).
    PastHorizon,
    /// No controller reading close enough in time to pair with the mask (a live feed:
    /// the encoder stream stalled or lags the camera by more than the allowed skew).
    EncoderStale {
        /// Seconds from the latest reading before the mask, if any.
        before_s: Option<f64>,
        /// Seconds to the earliest reading after it, if any.
        after_s: Option<f64>,
    },
    /// The mask's image could not be read (a live feed: a file that never became a valid
    /// PNG); the stream saw an empty mask in its place.
    MaskUnreadable {
        /// What the decoder said.
        reason: String,
    },
}

impl Degradation {
    /// A short machine-readable tag (the CSV's `degraded_reason`).
    pub fn tag(&self) -> &'static str {
        match self {
            Self::EmptyMask => "empty_mask",
            Self::ObjectsAbsent { .. } => "objects_absent",
            Self::TrackerLost { .. } => "tracker_lost",
            Self::Occluded { .. } => "occluded",
            Self::CameraMoved { .. } => "camera_moved",
            Self::ImplausibleMask { .. } => "implausible_mask",
            Self::MaskSize { .. } => "mask_size",
            Self::AngleCount { .. } => "angle_count",
            Self::NonFiniteAngle { .. } => "non_finite_angle",
            Self::BadTimestamp { .. } => "bad_timestamp",
            Self::TimestampGap { .. } => "timestamp_gap",
            Self::PastHorizon => "past_horizon",
            Self::EncoderStale { .. } => "encoder_stale",
            Self::MaskUnreadable { .. } => "mask_unreadable",
        }
    }

    /// Whether the camera's side caused it (the mask, its size, the frame timing), not the
    /// controller's stream or the residual model.
    pub fn is_camera(&self) -> bool {
        !matches!(
            self,
            Self::AngleCount { .. } | Self::NonFiniteAngle { .. } | Self::PastHorizon | Self::EncoderStale { .. }
        )
    }
}

impl fmt::Display for Degradation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::EmptyMask => write!(f, "the mask is empty"),
            Self::ObjectsAbsent { ids } => write!(f, "none of the robot's object ids ({ids}) is in the mask"),
            Self::TrackerLost { pixels, outside } => {
                write!(f, "{outside} of the mask's {pixels} foreground pixels are outside where the robot can be")
            }
            Self::Occluded { trailing: true, .. } => write!(f, "the frame follows an occluded frame closely"),
            Self::Occluded { static_present, pixels, range, .. } => match range {
                Some((lo, hi)) => {
                    write!(f, "{pixels} foreground pixels, outside the {lo}..={hi} expected at this phase")
                }
                None => write!(f, "only {:.0} % of the robot's base is visible", 100.0 * static_present),
            },
            Self::CameraMoved { registered, seen: Some(seen) } => write!(
                f,
                "the camera moved: the mask matches best at a shift of {seen:?} px, registered at {registered:?}"
            ),
            Self::CameraMoved { registered, seen: None } => {
                write!(f, "the camera moved (registered at {registered:?} px) and no shift explains it: refit")
            }
            Self::ImplausibleMask { pixels, range } => {
                write!(f, "the mask has {pixels} foreground pixels, outside the plausible {}..={}", range.0, range.1)
            }
            Self::MaskSize { got, expected } => {
                write!(f, "the mask is {} x {}, the model expects {} x {}", got.0, got.1, expected.0, expected.1)
            }
            Self::AngleCount { got, expected } => write!(f, "{got} reported angles, the model has {expected} joints"),
            Self::NonFiniteAngle { joint } => write!(f, "the reported angle of joint {joint} is not finite"),
            Self::BadTimestamp { previous, time_s } => {
                write!(f, "timestamp {time_s} s does not follow the previous {previous} s")
            }
            Self::TimestampGap { missing } => write!(f, "{missing} frames are missing before this one"),
            Self::PastHorizon => write!(f, "the phase is past the residual model's horizon"),
            Self::EncoderStale { before_s, after_s } => {
                let skew = |s: &Option<f64>| s.map_or("none".to_string(), |s| format!("{s:.3} s"));
                write!(
                    f,
                    "no controller reading close enough: the nearest before is {}, after {}",
                    skew(before_s),
                    skew(after_s)
                )
            }
            Self::MaskUnreadable { reason } => write!(f, "the mask cannot be read: {reason}"),
        }
    }
}

/// The detector's verdict on one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameReport {
    /// The frame's index in the stream (lost frames count, so a gap shows).
    pub frame: u64,
    /// The cycle it was assigned to (0-based) when it was reported.
    pub cycle: u64,
    /// Where in the nominal cycle the frame is: the phase tracked from vision
    /// for the phase-indexed model, frames since the cycle's start for the
    /// frame-indexed ones (MVGP, i.i.d.).
    pub phase: u64,
    /// The vision estimate `â_t` (radians), when the mask was usable.
    pub estimate: Option<Vec<f64>>,
    /// `r_t = a_t − â_t` (radians), when both were usable.
    pub residual: Option<Vec<f64>>,
    /// The predictive mean `m̂_t` of the residual (radians), when tested.
    pub predictive_mean: Option<Vec<f64>>,
    /// `Ω̂_t`: the predictive covariance is `Ω̂_t Σ` ([`crate::Detector::sigma`]).
    pub omega: Option<f64>,
    /// Per joint, the predictive sd (radians), when tested: `√(Ω̂_t Σ_jj)`,
    /// or the phase's spread for the phase-indexed model.
    pub predictive_sd: Option<Vec<f64>>,
    /// The tested statistic, when tested: `g_t` frame by frame, or what the
    /// detector accumulates (`DetectorParts::accumulation`): the MEWMA `T²`,
    /// the CUSUM's `‖S_t‖²` or the GLR statistic over its window.
    pub statistic: Option<f64>,
    /// The threshold in force.
    pub threshold: f64,
    /// Whether the frame raised an alarm (never on a degraded frame): the
    /// joint-space `statistic > threshold`, or the image channel's alarm.
    pub alarm: bool,
    /// The image channel's statistic, when the detector has one and tested the frame.
    pub image_statistic: Option<f64>,
    /// The image channel's threshold, when the detector has one.
    pub image_threshold: Option<f64>,
    /// Each joint's additive share of the statistic: `u_j (C⁻¹ u)_j` of
    /// `g_t` for the standardized innovation `u` (for the MVGP the same as
    /// `e_j (Σ⁻¹ e)_j / Ω̂`), or the same form in the accumulated state (they
    /// sum to the statistic; the largest points at the joints that disagree).
    pub contributions: Option<Vec<f64>>,
    /// Why the frame was not tested, if it was not.
    pub degraded: Option<Degradation>,
    /// The shift (columns, rows) the camera's image had moved by and the mask was moved back
    /// by before estimating; (0, 0) while the camera is where it was in the fit.
    pub camera_shift: (i32, i32),
    /// Whether the camera has vouched for no frame for longer than the model's limit (its
    /// own alert, apart from attack alarms: every frame of the stretch past the limit).
    pub vision_lost: bool,
}

impl FrameReport {
    /// The joint contributing most to `g_t`.
    pub fn top_joint(&self) -> Option<usize> {
        let c = self.contributions.as_ref()?;
        (0..c.len()).max_by(|&a, &b| c[a].total_cmp(&c[b]))
    }
}
