//! The trained network: prediction from masks, and the model file.

use std::path::Path;

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};
use vistr_data::{Angles, Mask};

use crate::error::{CnnError, Result, StoredModelError};
use crate::input::{downsample, input_size};
use crate::network::{Network, StoredTensor};

/// One epoch's losses (mean squared error on standardised angles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochReport {
    /// The epoch, from 0.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches.
    pub train_loss: f32,
    /// Loss on the validation frames after the epoch.
    pub validation_loss: f32,
}

/// The kind recorded in CNN model files.
pub const MODEL_KIND: &str = "vistr-cnn";
/// The payload version of CNN model files.
pub const MODEL_VERSION: u32 = 1;

/// Per-joint standardisation of the targets, so joints of different ranges
/// weigh alike in the loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Standardizer {
    mean: Vec<f64>,
    scale: Vec<f64>,
}

impl Standardizer {
    pub fn fit(rows: &[f64], joints: usize) -> Self {
        let n = (rows.len() / joints) as f64;
        let mean: Vec<f64> = (0..joints).map(|j| rows.iter().skip(j).step_by(joints).sum::<f64>() / n).collect();
        let scale = (0..joints)
            .map(|j| {
                let var = rows.iter().skip(j).step_by(joints).map(|x| (x - mean[j]).powi(2)).sum::<f64>() / n;
                // A joint that never moves keeps unit scale.
                if var > 0.0 { var.sqrt() } else { 1.0 }
            })
            .collect();
        Self { mean, scale }
    }

    pub fn apply(&self, rows: &[f64]) -> Vec<f64> {
        let joints = self.mean.len();
        rows.iter().enumerate().map(|(i, x)| (x - self.mean[i % joints]) / self.scale[i % joints]).collect()
    }

    pub fn invert(&self, row: &mut [f64]) {
        for (j, x) in row.iter_mut().enumerate() {
            *x = *x * self.scale[j] + self.mean[j];
        }
    }
}

/// A trained CNN state estimator: masks in, joint angles out (in the unit
/// of the training angles).
///
/// Serialisable with serde (for embedding in a larger model file); the network
/// is checked for shapes and finite values on deserialisation.
#[derive(Clone)]
pub struct CnnModel {
    network: Network,
    stored: Stored,
}

/// Everything a model file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Stored {
    parameters: Vec<StoredTensor>,
    joints: usize,
    mask_size: (usize, usize),
    downsample: usize,
    standardizer: Standardizer,
    history: Vec<(usize, f32, f32)>,
    best_epoch: usize,
}

impl Serialize for CnnModel {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        self.stored.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for CnnModel {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        let stored = Stored::deserialize(deserializer)?;
        Self::from_stored(stored).map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Debug for CnnModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CnnModel")
            .field("joints", &self.stored.joints)
            .field("mask_size", &self.stored.mask_size)
            .field("downsample", &self.stored.downsample)
            .field("best_epoch", &self.stored.best_epoch)
            .finish()
    }
}

impl CnnModel {
    pub(crate) fn new(
        parameters: &[StoredTensor],
        joints: usize,
        mask_size: (usize, usize),
        downsample: usize,
        standardizer: Standardizer,
        history: Vec<EpochReport>,
        best_epoch: usize,
    ) -> Result<Self> {
        let stored = Stored {
            parameters: parameters.to_vec(),
            joints,
            mask_size,
            downsample,
            standardizer,
            history: history.iter().map(|r| (r.epoch, r.train_loss, r.validation_loss)).collect(),
            best_epoch,
        };
        Self::from_stored(stored)
    }

    fn from_stored(stored: Stored) -> Result<Self> {
        let (height, width) = stored.mask_size;
        if stored.downsample == 0 || height == 0 || width == 0 {
            return Err(StoredModelError::EmptyInput { height, width, downsample: stored.downsample }.into());
        }
        let (joints, means, scales) = (stored.joints, stored.standardizer.mean.len(), stored.standardizer.scale.len());
        if means != joints || scales != joints {
            return Err(StoredModelError::StandardizerJoints { joints, means, scales }.into());
        }
        let network = Network::from_stored(&stored.parameters, stored.joints)?;
        Ok(Self { network, stored })
    }

    /// Number of joints predicted.
    pub fn joints(&self) -> usize {
        self.stored.joints
    }

    /// The mask size `(height, width)` the network takes.
    pub fn mask_size(&self) -> (usize, usize) {
        self.stored.mask_size
    }

    /// The input downsampling factor.
    pub fn downsample(&self) -> usize {
        self.stored.downsample
    }

    /// The epoch whose weights were kept.
    pub fn best_epoch(&self) -> usize {
        self.stored.best_epoch
    }

    /// Losses per epoch.
    pub fn history(&self) -> Vec<EpochReport> {
        self.stored
            .history
            .iter()
            .map(|&(epoch, train_loss, validation_loss)| EpochReport { epoch, train_loss, validation_loss })
            .collect()
    }

    /// The joint angles seen in one mask.
    ///
    /// # Errors
    /// A mask of another size than the training masks.
    pub fn predict(&self, mask: &Mask) -> Result<Vec<f64>> {
        Ok(self.predict_batch(std::slice::from_ref(mask))?.into_vec())
    }

    /// The joint angles seen in each mask (one frame a mask), run as batches.
    ///
    /// # Errors
    /// A mask of another size than the training masks.
    pub fn predict_batch(&self, masks: &[Mask]) -> Result<Angles> {
        let (height, width) = self.stored.mask_size;
        let (in_h, in_w) = input_size(height, width, self.stored.downsample);
        let mut out = Angles::from_rows(self.stored.joints, Vec::with_capacity(masks.len() * self.stored.joints));
        let mut cell = Vec::new();
        for chunk in masks.chunks(256) {
            let mut input = Vec::with_capacity(chunk.len() * in_h * in_w);
            for mask in chunk {
                if (mask.height(), mask.width()) != (height, width) {
                    return Err(CnnError::MaskSize {
                        height,
                        width,
                        found_height: mask.height(),
                        found_width: mask.width(),
                    });
                }
                downsample(mask, self.stored.downsample, &mut cell);
                input.extend_from_slice(&cell);
            }
            let x = Tensor::from_vec(input, (chunk.len(), 1, in_h, in_w), &Device::Cpu)?;
            for row in self.network.forward(&x)?.to_vec2::<f32>()? {
                let mut angles: Vec<f64> = row.into_iter().map(f64::from).collect();
                self.stored.standardizer.invert(&mut angles);
                out.push_frame(&angles);
            }
        }
        Ok(out)
    }

    /// Saves the model through the vistr model-file container.
    ///
    /// # Errors
    /// A failed write (the previous file, if any, is left as it was).
    pub fn save(&self, path: impl AsRef<Path>) -> vistr_data::Result<()> {
        vistr_data::model_file::save(path, MODEL_KIND, MODEL_VERSION, &self.stored)
    }

    /// Loads a model saved by [`CnnModel::save`].
    ///
    /// # Errors
    /// A missing, truncated, corrupt or foreign file, or one whose network is invalid.
    pub fn load(path: impl AsRef<Path>) -> vistr_data::Result<Self> {
        let path = path.as_ref();
        let stored: Stored = vistr_data::model_file::load(path, MODEL_KIND, MODEL_VERSION)?;
        Self::from_stored(stored)
            .map_err(|e| vistr_data::DataError::ModelFile { path: path.to_path_buf(), message: e.to_string() })
    }
}
