//! The i.i.d. Gaussian residual model of the paper's baselines.
//!
//! `r_t^i ~ N(m_1, Σ_1)` independently over frames and replications, with
//! the closed-form maximum-likelihood estimates
//! `m̂_1 = (1/NT) Σ_i Σ_t r_t^i` and
//! `Σ̂_1 = (1/NT) Σ_i Σ_t (r_t^i − m̂_1)(r_t^i − m̂_1)ᵀ`.
//! Its one-step predictive is the same `N(m̂_1, Σ̂_1)` at every frame.

use faer::Mat;

use crate::dense::RowMajor;
use crate::error::{GpError, Result};
use crate::predictive::{
    FrameScore, OneStepConfig, OneStepPredictor, Prediction, PredictorState, ResidualModel, SigmaFactor,
};

/// How an [`IidGaussian`] is fitted. Its closed-form maximum-likelihood
/// estimates have nothing to set: this gives the i.i.d. model the fit of
/// every model of the crate, settings, [`IidSettings::check`], then
/// [`CheckedIidSettings::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub struct IidSettings {}

/// Settings that passed [`IidSettings::check`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckedIidSettings(IidSettings);

impl IidSettings {
    /// Checks the settings (there are none to refuse).
    ///
    /// # Errors
    /// None today; a `Result` like every model's `check`.
    pub fn check(&self) -> Result<CheckedIidSettings> {
        Ok(CheckedIidSettings(*self))
    }
}

/// The fitted i.i.d. model.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IidGaussian {
    mean: Vec<f64>,
    sigma: RowMajor,
    samples: usize,
}

impl CheckedIidSettings {
    /// The settings.
    pub fn settings(&self) -> &IidSettings {
        &self.0
    }

    /// Fits to replications (`T_i × J`; lengths may differ, every frame is
    /// one sample).
    ///
    /// # Errors
    /// [`GpError::TooFewReplications`] for none, [`GpError::NoJoints`],
    /// [`GpError::TooFewFrames`] for fewer than two frames in all,
    /// [`GpError::ReplicationJoints`] if the joint counts differ,
    /// [`GpError::NonFiniteReplication`] for a value that is not finite,
    /// [`GpError::NotPositiveDefinite`] if `Σ̂_1` is singular.
    pub fn fit(&self, replications: &[Mat<f64>]) -> Result<IidGaussian> {
        let j = crate::data::checked_joints(replications)?;
        let mut count = 0usize;
        let mut mean = vec![0.0; j];
        for r in replications {
            for t in 0..r.nrows() {
                for (c, m) in mean.iter_mut().enumerate() {
                    *m += r[(t, c)];
                }
            }
            count += r.nrows();
        }
        if j == 0 {
            return Err(GpError::NoJoints);
        }
        if count < 2 {
            return Err(GpError::TooFewFrames { got: count, need: 2 });
        }
        for m in &mut mean {
            *m /= count as f64;
        }
        let mut sigma = Mat::<f64>::zeros(j, j);
        for r in replications {
            for t in 0..r.nrows() {
                for a in 0..j {
                    let da = r[(t, a)] - mean[a];
                    for b in 0..=a {
                        sigma[(a, b)] += da * (r[(t, b)] - mean[b]);
                    }
                }
            }
        }
        for a in 0..j {
            for b in 0..=a {
                let v = sigma[(a, b)] / count as f64;
                sigma[(a, b)] = v;
                sigma[(b, a)] = v;
            }
        }
        SigmaFactor::new(&sigma, "Sigma")?;
        Ok(IidGaussian { mean, sigma: RowMajor::from_mat(sigma.as_ref()), samples: count })
    }
}

impl IidGaussian {
    /// `m̂_1`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// `Σ̂_1`.
    pub fn sigma(&self) -> Mat<f64> {
        self.sigma.to_mat()
    }

    /// Number of frames it was fitted to (`NT`).
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// A predictor (the same distribution at every frame, so `config` is not
    /// used: the model neither conditions on the cycle nor has a grid).
    ///
    /// # Errors
    /// [`GpError::NotPositiveDefinite`] if `Σ̂_1` is not positive definite
    /// (only possible for a value deserialised from elsewhere).
    pub fn one_step(&self, _config: &OneStepConfig) -> Result<IidPredictor> {
        let sigma = self.sigma();
        Ok(IidPredictor {
            factor: SigmaFactor::new(&sigma, "Sigma")?,
            sigma,
            mean: self.mean.clone(),
            frame: 0,
            scratch: vec![0.0; self.mean.len()],
        })
    }
}

/// One-step predictor of the i.i.d. model.
#[derive(Debug, Clone)]
pub struct IidPredictor {
    factor: SigmaFactor,
    sigma: Mat<f64>,
    mean: Vec<f64>,
    frame: usize,
    scratch: Vec<f64>,
}

impl OneStepPredictor for IidPredictor {
    fn joints(&self) -> usize {
        self.mean.len()
    }

    fn next_frame(&self) -> usize {
        self.frame
    }

    fn reset(&mut self) {
        self.frame = 0;
    }

    fn predict(&self) -> Result<Prediction> {
        Ok(Prediction { frame: self.frame, mean: self.mean.clone(), omega: 1.0, sigma: self.sigma.clone() })
    }

    fn step(&mut self, residual: &[f64]) -> Result<FrameScore> {
        if residual.len() != self.mean.len() {
            return Err(GpError::DimensionMismatch { expected: self.mean.len(), got: residual.len() });
        }
        for ((e, r), m) in self.scratch.iter_mut().zip(residual).zip(&self.mean) {
            *e = r - m;
        }
        let g = self.factor.quadratic_in_place(&mut self.scratch);
        let t = self.frame;
        self.frame += 1;
        Ok(self.factor.score(t, g, 1.0))
    }

    fn skip(&mut self) -> Result<()> {
        self.frame += 1;
        Ok(())
    }

    fn state(&self) -> PredictorState {
        PredictorState { frame: self.frame, observed: 0, history: Vec::new() }
    }

    fn restore(&mut self, state: PredictorState) -> Result<()> {
        if !state.history.is_empty() {
            return Err(state.mismatch(None, 0));
        }
        self.frame = state.frame;
        Ok(())
    }
}

impl ResidualModel for IidGaussian {
    fn joints(&self) -> usize {
        self.mean.len()
    }

    fn predictor(&self, config: &OneStepConfig) -> Result<Box<dyn OneStepPredictor>> {
        Ok(Box::new(self.one_step(config)?))
    }
}
