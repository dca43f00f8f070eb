//! Training settings and the training loop: 80/20 split, mini-batches, Adam,
//! MSE on standardised targets, early stopping on the validation loss.

use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use vistr_data::{Angles, Mask};

use crate::error::{CnnError, Result};
use crate::input::{downsample, input_size};
use crate::model::{CnnModel, EpochReport, Standardizer};
use crate::network::Network;

/// How to train the CNN. `Default` is the paper's recipe (batches of 64,
/// Adam at 1e-3, 80/20 split, early stopping) with the input shrunk 8x and
/// every 4th frame used, which is what 2 CPU cores can train in about a minute
/// at paper scale (see `docs/cnn.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct CnnSettings {
    /// Input downsampling factor (block average); 1 keeps full resolution.
    pub downsample: usize,
    /// Use every `frame_stride`-th training frame.
    pub frame_stride: usize,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Share of the frames held out for early stopping.
    pub validation_share: f64,
    /// Upper bound on the number of epochs.
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation loss.
    pub patience: usize,
    /// Seed of the initialisation, the split and the batch order.
    pub seed: u64,
}

impl Default for CnnSettings {
    fn default() -> Self {
        Self {
            downsample: 8,
            frame_stride: 4,
            batch_size: 64,
            learning_rate: 1e-3,
            validation_share: 0.2,
            max_epochs: 60,
            patience: 6,
            seed: 0,
        }
    }
}

impl CnnSettings {
    /// The defaults for masks `width` pixels wide: inputs block-averaged to
    /// 20 cells across (15 x 20 at 480 x 640), every frame, at most 30
    /// epochs. Chosen by measurement on the simulator's paper preset
    /// (`docs/cnn.md`, example `defaults_study`): the number of training
    /// frames mattered far more than the input resolution, and finer inputs
    /// cost training time in proportion to their cells.
    pub fn for_width(width: usize) -> Self {
        Self { downsample: (width / 20).max(1), frame_stride: 1, max_epochs: 30, ..Self::default() }
    }

    /// Checks every setting, before any data is read.
    ///
    /// # Errors
    /// [`CnnError::InvalidSetting`] naming the first bad setting, with its
    /// value: a zero `downsample`, `frame_stride`, `batch_size` or
    /// `max_epochs`, a `learning_rate` that is not finite and positive, a
    /// `validation_share` outside (0, 1).
    pub fn check(&self) -> Result<CheckedCnnSettings> {
        let invalid = |name, value, reason| Err(CnnError::InvalidSetting { name, value, reason });
        for (name, count) in [
            ("downsample", self.downsample),
            ("frame_stride", self.frame_stride),
            ("batch_size", self.batch_size),
            ("max_epochs", self.max_epochs),
        ] {
            if count == 0 {
                return invalid(name, 0.0, "must be at least 1");
            }
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return invalid("learning_rate", self.learning_rate, "must be finite and positive");
        }
        if !(self.validation_share > 0.0 && self.validation_share < 1.0) {
            return invalid("validation_share", self.validation_share, "must be in (0, 1)");
        }
        Ok(CheckedCnnSettings(self.clone()))
    }
}

/// Settings that passed [`CnnSettings::check`]; they train models.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedCnnSettings(CnnSettings);

impl CheckedCnnSettings {
    /// The settings.
    pub fn settings(&self) -> &CnnSettings {
        &self.0
    }

    /// Trains on masks and their angles (one frame of `angles` a mask, any
    /// unit), calling `on_epoch` after every epoch. The masks are read one at
    /// a time, so they may stream from disk. The returned model holds the
    /// weights of the epoch with the lowest validation loss.
    ///
    /// # Errors
    /// Masks of different sizes ([`CnnError::FrameSize`]), non-finite angles
    /// ([`CnnError::FrameAngles`]), another number of masks than of frames
    /// ([`CnnError::FrameCount`]), no frames or too few for a split
    /// ([`CnnError::NoFrames`], [`CnnError::TooFewFrames`]), or a diverging
    /// loss.
    pub fn fit<I>(&self, masks: I, angles: &Angles, mut on_epoch: impl FnMut(&EpochReport)) -> Result<CnnModel>
    where
        I: IntoIterator<Item = Mask>,
    {
        let settings = &self.0;
        let joints = angles.joints();
        let mut size = None;
        let mut inputs: Vec<f32> = Vec::new();
        let mut targets: Vec<f64> = Vec::new();
        let mut cell = Vec::new();
        let mut masks = masks.into_iter();
        let mut count = 0;
        for (index, mask) in masks.by_ref().enumerate() {
            count = index + 1;
            if index >= angles.frames() {
                break;
            }
            if !index.is_multiple_of(settings.frame_stride) {
                continue;
            }
            let (height, width) = (mask.height(), mask.width());
            let (first_height, first_width) = *size.get_or_insert((height, width));
            if (first_height, first_width) != (height, width) {
                return Err(CnnError::FrameSize { frame: index, height, width, first_height, first_width });
            }
            let frame = angles.frame(index);
            if frame.iter().any(|a| !a.is_finite()) {
                return Err(CnnError::FrameAngles { frame: index, joints, angles: frame.to_vec() });
            }
            downsample(&mask, settings.downsample, &mut cell);
            inputs.extend_from_slice(&cell);
            targets.extend_from_slice(frame);
        }
        let count = count + masks.count();
        if count != angles.frames() {
            return Err(CnnError::FrameCount { masks: count, frames: angles.frames() });
        }
        let Some((height, width)) = size else {
            return Err(CnnError::NoFrames);
        };
        let frames = targets.len() / joints;
        let validation = ((frames as f64) * settings.validation_share).round() as usize;
        if validation == 0 || validation == frames {
            return Err(CnnError::TooFewFrames { frames, validation_share: settings.validation_share });
        }
        let standardizer = Standardizer::fit(&targets, joints);
        let scaled: Vec<f32> = standardizer.apply(&targets).into_iter().map(|x| x as f32).collect();

        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
        let mut order: Vec<usize> = (0..frames).collect();
        order.shuffle(&mut rng);
        let (validation_rows, train_rows) = order.split_at(validation);
        let (in_h, in_w) = input_size(height, width, settings.downsample);
        let cells = in_h * in_w;
        let batch = |rows: &[usize]| -> Result<(Tensor, Tensor)> {
            let x: Vec<f32> = rows.iter().flat_map(|&r| inputs[r * cells..(r + 1) * cells].iter().copied()).collect();
            let y: Vec<f32> = rows.iter().flat_map(|&r| scaled[r * joints..(r + 1) * joints].iter().copied()).collect();
            Ok((
                Tensor::from_vec(x, (rows.len(), 1, in_h, in_w), &Device::Cpu)?,
                Tensor::from_vec(y, (rows.len(), joints), &Device::Cpu)?,
            ))
        };

        let network = Network::init(joints, &mut rng)?;
        let params = ParamsAdamW { lr: settings.learning_rate, weight_decay: 0.0, ..Default::default() };
        let mut optimizer = AdamW::new(network.vars(), params)?;
        let mut train_rows = train_rows.to_vec();
        let mut best = (f32::INFINITY, network.to_stored()?, 0usize);
        let mut history = Vec::new();
        for epoch in 0..settings.max_epochs {
            train_rows.shuffle(&mut rng);
            let mut total = 0.0f32;
            for rows in train_rows.chunks(settings.batch_size) {
                let (x, y) = batch(rows)?;
                let loss = candle_nn::loss::mse(&network.forward(&x)?, &y)?;
                optimizer.backward_step(&loss)?;
                total += loss.to_scalar::<f32>()? * rows.len() as f32;
            }
            let train_loss = total / train_rows.len() as f32;
            let mut validation_total = 0.0f32;
            for rows in validation_rows.chunks(256) {
                let (x, y) = batch(rows)?;
                validation_total +=
                    candle_nn::loss::mse(&network.forward(&x)?, &y)?.to_scalar::<f32>()? * rows.len() as f32;
            }
            let validation_loss = validation_total / validation_rows.len() as f32;
            if !train_loss.is_finite() || !validation_loss.is_finite() {
                return Err(CnnError::Diverged { epoch, loss: train_loss });
            }
            let report = EpochReport { epoch, train_loss, validation_loss };
            on_epoch(&report);
            history.push(report);
            if validation_loss < best.0 {
                best = (validation_loss, network.to_stored()?, epoch);
            } else if epoch - best.2 >= settings.patience {
                break;
            }
        }
        CnnModel::new(&best.1, joints, (height, width), settings.downsample, standardizer, history, best.2)
    }
}
