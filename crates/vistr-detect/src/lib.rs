#![doc = include_str!("../README.md")]
//!
//! # Modules, in reading order
//!
//! | concept | module |
//! | --- | --- |
//! | accumulating evidence over frames (per frame, MEWMA) | [`accumulate`] |
//! | the state-estimator trait, cross-fitting and hold-out | [`estimator`] |
//! | the residual model (MVGP, i.i.d. or phase-indexed) | [`residuals`] |
//! | thresholds: `χ²` quantile, calibrated, or by bootstrap | [`threshold`] |
//! | a generative model of nominal residual cycles | [`generator`] |
//! | the threshold by a parametric bootstrap of the fit | [`bootstrap`] |
//! | cycle boundaries from the vision estimate | [`cycle`] |
//! | the settings, checked before any data is read | [`settings`] |
//! | fitting a detector on nominal runs | [`fit`] |
//! | a frame in, a report out | [`frame`] |
//! | the fitted detector and its parts | [`detector`] |
//! | the residual's one-step predictive at a frame's phase (private) | `predictor` |
//! | the online stream: validate, estimate, score, accumulate, fuse | [`stream`] |
//! | checkpoints of a stream, resumed exactly | [`checkpoint`] |
//! | what identifies a model's content | [`fingerprint`] |
//! | model files | [`store`] |
//! | the cycle phase from vision (online alignment to a template) | [`phase`] |
//! | the image-space channel (mask coefficients by phase) | [`image_channel`] |
//! | camera health from the mask alone, re-registering a bumped camera | [`camera`] |
//!
//! Metrics on ground truth and the attacker who knows the detector are the
//! evaluation's, in the `vistr-eval` crate. With the `shared-estimates` feature
//! (which `vistr-eval` turns on), several residual models can be fitted on one
//! estimator fit and several streams fed estimates computed once.
#![forbid(unsafe_code)]

pub mod accumulate;
pub mod bootstrap;
pub mod camera;
pub mod checkpoint;
pub mod cycle;
pub mod detector;
pub mod error;
pub mod estimator;
pub mod fingerprint;
pub mod fit;
pub mod frame;
pub mod generator;
pub mod image_channel;
pub mod phase;
mod predictor;
mod quantile;
mod recent;
pub mod residuals;
pub mod settings;
pub mod store;
pub mod stream;
pub mod summary;
pub mod threshold;

pub use accumulate::Accumulation;
pub use bootstrap::{BootstrapSettings, BootstrapSummary};
pub use camera::{CameraSettings, CameraTemplate};
pub use checkpoint::{STREAM_KIND, STREAM_VERSION};
pub use cycle::CycleModel;
pub use detector::{Detector, DetectorParts, ModelInfo, PhaseSource};
pub use error::{DetectError, FitDataError, Inconsistency, Result, SettingsError};
pub use estimator::{Estimator, EstimatorFit, EstimatorSettings, ResidualSource, StateEstimator, TrainingRun};
pub use fingerprint::ModelFingerprint;
pub use fit::{FitProgress, FitStage};
pub use frame::{Degradation, FrameInput, FrameReport};
pub use generator::{CycleGenerator, GeneratorSettings};
pub use image_channel::{ImageChannel, ImageChannelSettings};
pub use phase::{PhaseTemplate, PhaseTracker};
pub use residuals::{ResidualFit, Residuals};
pub use settings::{CheckedDetectorSettings, DetectorSettings, RECOMMENDED_TERMS, ResidualSettings, ThresholdSettings};
pub use store::{MODEL_KIND, MODEL_VERSION};
pub use stream::DetectorStream;
pub use summary::FitSummary;
pub use threshold::{Calibration, Threshold, ThresholdRule};
