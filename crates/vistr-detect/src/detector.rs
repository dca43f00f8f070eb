//! The fitted detector: the parts a model file holds, checked to agree with each other.

use std::sync::{Arc, OnceLock};

use serde::{Deserialize, Serialize};
use vistr_data::{MaskCleanup, ObjectIds, model_file};

use crate::accumulate::Accumulation;
use crate::camera::CameraTemplate;
use crate::cycle::CycleModel;
use crate::error::{DetectError, Inconsistency, Result, SettingsError};
use crate::estimator::{Estimator, StateEstimator};
use crate::fingerprint::ModelFingerprint;
use crate::image_channel::{ImageChannel, ImageRuntime};
use crate::phase::PhaseTemplate;
use crate::predictor::ResidualPredictor;
use crate::residuals::Residuals;
use crate::summary::FitSummary;
use crate::threshold::Threshold;

/// What the detector was fitted for: the cell's robot, joints and camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Robot model, as the dataset names it.
    pub robot: String,
    /// Joint names, in the order of the reported angles.
    pub joints: Vec<String>,
    /// Frames per second (timestamps further apart than 1.5 frames mean lost frames).
    pub fps: f64,
    /// Mask height.
    pub height: usize,
    /// Mask width.
    pub width: usize,
    /// The mask labels that are the robot (the dataset's `object_ids`), `None` for masks
    /// whose every non-zero pixel is the robot. Live masks are decoded with them, and a
    /// frame whose robot mask is empty is reported [`crate::Degradation::ObjectsAbsent`].
    pub object_ids: Option<ObjectIds>,
}

impl ModelInfo {
    /// The cell a dataset was recorded in.
    pub fn of_dataset(info: &vistr_data::DatasetInfo) -> Self {
        Self {
            robot: info.robot.clone(),
            joints: info.joints.clone(),
            fps: info.fps,
            height: info.height,
            width: info.width,
            object_ids: info.object_ids.clone(),
        }
    }
}

/// Where in its cycle a frame is: the phase its residual is scored at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PhaseSource {
    /// Tracked from vision along a template of the nominal cycle (for the phase-indexed
    /// residual model).
    Vision {
        /// The template the phase is tracked along.
        template: PhaseTemplate,
        /// `T`: the mean length of the nominal fit cycles, in frames (a timestamp gap of
        /// more than ten cycles loses the phase).
        nominal_length: usize,
    },
    /// Frames since the cycle's start, the boundaries found from vision's end template
    /// (for the frame-indexed models: MVGP, i.i.d.).
    FrameCount(CycleModel),
}

impl PhaseSource {
    /// `T`, the nominal cycle length in frames.
    pub fn nominal_length(&self) -> usize {
        match self {
            Self::Vision { nominal_length, .. } => *nominal_length,
            Self::FrameCount(cycle) => cycle.nominal_length,
        }
    }

    /// The vision template, when the phase is tracked from vision.
    pub fn template(&self) -> Option<&PhaseTemplate> {
        match self {
            Self::Vision { template, .. } => Some(template),
            Self::FrameCount(_) => None,
        }
    }
}

/// Everything needed to detect, as one value (what a model file holds).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DetectorParts {
    /// The cell.
    pub info: ModelInfo,
    /// Mask → angles.
    pub estimator: Estimator,
    /// The residuals' one-step predictive.
    pub residuals: Residuals,
    /// How the tested statistic is formed from the one-step innovations.
    pub accumulation: Accumulation,
    /// When `g_t` raises an alarm.
    pub threshold: Threshold,
    /// Where in its cycle a frame is: from vision for the phase-indexed residual model,
    /// by frame count for the others.
    pub phase: PhaseSource,
    /// The image-space channel, fused with the joint-space test (each at
    /// `α/2`); only with the phase tracked from vision.
    pub image: Option<ImageChannel>,
    /// What is done to every mask before the estimator and the image channel see it.
    pub cleanup: MaskCleanup,
    /// Foreground pixel counts outside this range make a frame degraded.
    pub plausible_pixels: (u64, u64),
    /// The camera's nominal view: each frame's mask is checked against it, and a bumped
    /// camera re-registered (`None`: only the checks above).
    pub camera: Option<CameraTemplate>,
    /// How the fit went.
    pub summary: FitSummary,
}

/// A fitted detector: a state estimator, a residual model and a threshold.
///
/// Immutable and cheap to clone (the parts are shared); any number of
/// streams (`Detector::stream`), each owning a clone, can run on one detector, on any
/// threads.
#[derive(Clone, Debug)]
pub struct Detector {
    fitted: Arc<Fitted>,
}

/// The parts and what is derived from them once, when the detector is built.
#[derive(Debug)]
pub(crate) struct Fitted {
    pub parts: DetectorParts,
    /// `C⁻¹`, `J x J` row-major: the inverse of the predictive correlation,
    /// the metric of the standardized innovations.
    pub correlation_inverse: Vec<f64>,
    /// `½ log |C|`.
    pub half_log_det_correlation: f64,
    /// Cloned into every new stream (the MVGP's weights are computed once, here).
    pub predictor: ResidualPredictor,
    /// The image channel's projection (derived from its stored bases).
    pub image: Option<ImageRuntime>,
    /// What checkpoints are bound to, computed on first use.
    fingerprint: OnceLock<ModelFingerprint>,
}

/// Why the parts disagree, if they do.
fn disagreement(parts: &DetectorParts) -> std::result::Result<(), Inconsistency> {
    let j = parts.info.joints.len();
    let (h, w) = parts.estimator.mask_size();
    let count =
        |what, got, expected| if got == expected { Ok(()) } else { Err(Inconsistency::Count { what, got, expected }) };
    count("the estimator's joints (one per joint name)", parts.estimator.joints(), j)?;
    count("the residual model's joints (one per joint name)", parts.residuals.joints(), j)?;
    let cell = (parts.info.height, parts.info.width);
    if (h, w) != cell {
        return Err(Inconsistency::MaskSize { what: "the estimator", got: (h, w), expected: cell });
    }
    if !(parts.info.fps.is_finite() && parts.info.fps > 0.0) {
        return Err(Inconsistency::NonFinite { what: "the frame rate" });
    }
    if !parts.threshold.value.is_finite() {
        return Err(Inconsistency::NonFinite { what: "the threshold" });
    }
    parts.accumulation.check()?;
    match (&parts.phase, &parts.residuals) {
        (PhaseSource::Vision { template, .. }, Residuals::Phase { model, .. }) => {
            template.check()?;
            count("the phase template's joints", template.joints(), j)?;
            count("the phase template's phases (the residual model's)", template.phases(), model.phases())?;
        }
        (PhaseSource::FrameCount(_), Residuals::Phase { .. }) => {
            return Err(Inconsistency::Mismatch("a phase-indexed residual model needs the phase tracked from vision"));
        }
        (PhaseSource::Vision { .. }, _) => {
            return Err(Inconsistency::Mismatch(
                "the phase tracked from vision is only used by a phase-indexed residual model",
            ));
        }
        (PhaseSource::FrameCount(cycle), _) => {
            count("the cycle template's weights (one per joint)", cycle.weights.len(), j)?;
            if !cycle.template.len().is_multiple_of(j) || cycle.nominal_length == 0 {
                return Err(Inconsistency::Mismatch("the cycle template is not whole frames of a non-empty cycle"));
            }
        }
    }
    parts.cleanup.check().map_err(SettingsError::from)?;
    if let Some(camera) = &parts.camera {
        camera.check(h, w)?;
    }
    match (&parts.image, &parts.phase) {
        (Some(channel), PhaseSource::Vision { .. }) => {
            channel.check()?;
            if channel.mask_size() != (h, w) {
                return Err(Inconsistency::MaskSize {
                    what: "the image channel",
                    got: channel.mask_size(),
                    expected: (h, w),
                });
            }
        }
        (Some(_), PhaseSource::FrameCount(_)) => {
            return Err(Inconsistency::Mismatch("the image channel needs the phase from vision"));
        }
        (None, _) => {}
    }
    Ok(())
}

impl Detector {
    /// Assembles a detector from parts.
    ///
    /// # Errors
    /// [`DetectError::Parts`] if the parts disagree, [`DetectError::Residuals`] if
    /// the residual model's predictor cannot be built.
    pub fn from_parts(parts: DetectorParts) -> Result<Self> {
        disagreement(&parts).map_err(DetectError::Parts)?;
        let image = parts.image.as_ref().map(ImageChannel::runtime).transpose()?;
        let (correlation_inverse, half_log_det_correlation) = parts.residuals.correlation_inverse()?;
        let predictor = parts.residuals.predictor()?;
        Ok(Self {
            fitted: Arc::new(Fitted {
                parts,
                correlation_inverse,
                half_log_det_correlation,
                predictor,
                image,
                fingerprint: OnceLock::new(),
            }),
        })
    }

    pub(crate) fn fitted(&self) -> &Fitted {
        &self.fitted
    }

    /// The parts.
    pub fn parts(&self) -> &DetectorParts {
        &self.fitted.parts
    }

    /// The cell it was fitted for.
    pub fn info(&self) -> &ModelInfo {
        &self.fitted.parts.info
    }

    /// The number of joints `J`.
    pub fn joints(&self) -> usize {
        self.fitted.parts.info.joints.len()
    }

    /// The threshold in force.
    pub fn threshold(&self) -> &Threshold {
        &self.fitted.parts.threshold
    }

    /// `Σ`: a frame's predictive covariance is `Ω̂_t Σ`.
    pub fn sigma(&self) -> faer::Mat<f64> {
        self.fitted.parts.residuals.sigma()
    }

    /// `C⁻¹`, `J x J` row-major: the inverse of the predictive correlation
    /// (the same at every frame; computed once, when the detector is built).
    /// A frame's innovation divided by its predictive sd
    /// ([`crate::FrameReport::predictive_sd`]) has covariance `C`.
    pub fn correlation_inverse(&self) -> &[f64] {
        &self.fitted.correlation_inverse
    }

    /// `½ log |C|`.
    pub fn half_log_det_correlation(&self) -> f64 {
        self.fitted.half_log_det_correlation
    }

    /// What identifies this model's content: the CRC-32 and length of its encoded parts
    /// (the payload of its model file). A stream's checkpoint is bound to it.
    ///
    /// # Errors
    /// [`DetectError::Data`] if the parts do not encode (they always do for a fitted or
    /// loaded detector).
    pub fn fingerprint(&self) -> Result<ModelFingerprint> {
        if let Some(f) = self.fitted.fingerprint.get() {
            return Ok(*f);
        }
        let (crc32, bytes) = model_file::fingerprint(&self.fitted.parts)?;
        Ok(*self.fitted.fingerprint.get_or_init(|| ModelFingerprint { crc32, bytes }))
    }
}
