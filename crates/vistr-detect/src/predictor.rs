//! The residual's one-step predictive at a frame's phase, for every residual model: what
//! the stream and the fit's calibration both score innovations against.
//!
//! The MVGP and the i.i.d. model condition on (or count) the current cycle's earlier
//! frames, so their predictor carries state and the phase is its own frame count; the
//! phase-indexed model is a table looked up at the phase the stream tracked from vision
//! and carries none.

use std::sync::Arc;

use vistr_gp::gaussian::{IidPredictor, PhaseIndexed};
use vistr_gp::{MvgpPredictor, OneStepPredictor, PredictorState};

use crate::error::{DetectError, Inconsistency, Result};

/// What a frame is tested against: the predictive mean and per-joint sd (its correlation
/// is the model's, the same at every frame).
pub(crate) struct Predicted {
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    pub omega: f64,
}

impl Predicted {
    /// A one-step prediction's: sd `√(Ω̂ Σ_jj)`.
    fn of(prediction: vistr_gp::Prediction) -> Self {
        let sd = (0..prediction.mean.len()).map(|c| (prediction.omega * prediction.sigma[(c, c)]).sqrt()).collect();
        Self { mean: prediction.mean, sd, omega: prediction.omega }
    }

    /// The phase-indexed model's at `phase`.
    fn at_phase(model: &PhaseIndexed, phase: usize) -> Self {
        Self { mean: model.mean(phase).to_vec(), sd: model.sd(phase).to_vec(), omega: 1.0 }
    }
}

/// `(r − m̂) / sd`, joint by joint: covariance `C` under the model.
pub(crate) fn standardized(residual: &[f64], mean: &[f64], sd: &[f64]) -> Vec<f64> {
    residual.iter().zip(mean).zip(sd).map(|((r, m), s)| (r - m) / s).collect()
}

/// A residual model's one-step predictor along one stream (cheap to clone: the MVGP's
/// weight table and the phase table are shared).
#[derive(Clone, Debug)]
pub(crate) enum ResidualPredictor {
    /// The MVGP's, conditioned on the cycle's earlier residuals.
    Mvgp(MvgpPredictor),
    /// The i.i.d. model's.
    Iid(IidPredictor),
    /// The phase-indexed model's table.
    Phase(Arc<PhaseIndexed>),
}

impl ResidualPredictor {
    /// The predictive of the frame at `phase`. The MVGP and i.i.d. predictors are at
    /// their own next frame, which the stream keeps equal to the phase it reports.
    ///
    /// # Errors
    /// [`DetectError::Residuals`] past the predictor's horizon.
    pub fn predict(&self, phase: usize) -> Result<Predicted> {
        match self {
            Self::Mvgp(p) => Ok(Predicted::of(p.predict()?)),
            Self::Iid(p) => Ok(Predicted::of(p.predict()?)),
            Self::Phase(model) => Ok(Predicted::at_phase(model, phase)),
        }
    }

    /// Appends the frame's residual to the cycle's history (`None`: the frame was not
    /// observed, and later frames condition only on what follows it).
    ///
    /// # Errors
    /// [`DetectError::Residuals`] past the horizon or for a residual of the wrong length; the
    /// history is then unchanged.
    pub fn observe(&mut self, residual: Option<&[f64]>) -> Result<()> {
        let conditioned: &mut dyn OneStepPredictor = match self {
            Self::Mvgp(p) => p,
            Self::Iid(p) => p,
            Self::Phase(_) => return Ok(()),
        };
        match residual {
            Some(r) => conditioned.step(r).map(|_| ())?,
            None => conditioned.skip()?,
        }
        Ok(())
    }

    /// Forgets the cycle: the next frame is the first of a new one.
    pub fn restart(&mut self) {
        match self {
            Self::Mvgp(p) => p.reset(),
            Self::Iid(p) => p.reset(),
            Self::Phase(_) => {}
        }
    }

    /// The state a checkpoint saves (`None` for the stateless phase table).
    pub fn state(&self) -> Option<PredictorState> {
        match self {
            Self::Mvgp(p) => Some(p.state()),
            Self::Iid(p) => Some(p.state()),
            Self::Phase(_) => None,
        }
    }

    /// Continues from a saved [`ResidualPredictor::state`].
    ///
    /// # Errors
    /// [`DetectError::Checkpoint`] if `state` is not of this predictor.
    pub fn restore(&mut self, state: Option<PredictorState>) -> Result<()> {
        let restored = match (self, state) {
            (Self::Mvgp(p), Some(s)) => p.restore(s),
            (Self::Iid(p), Some(s)) => p.restore(s),
            (Self::Phase(_), None) => Ok(()),
            (_, Some(_)) => {
                return Err(DetectError::Checkpoint(Inconsistency::Mismatch(
                    "the checkpoint has residual predictor state, the model's predictor keeps none",
                )));
            }
            (_, None) => {
                return Err(DetectError::Checkpoint(Inconsistency::Mismatch(
                    "the checkpoint has no residual predictor state, the model's predictor needs one",
                )));
            }
        };
        restored.map_err(|e| DetectError::Checkpoint(Inconsistency::Residuals(e)))
    }
}
