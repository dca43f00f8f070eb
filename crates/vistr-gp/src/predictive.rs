//! The one-step-ahead predictive interface every residual model implements.
//!
//! A detector walks through a cycle frame by frame: it asks the predictor for
//! the predictive distribution `N(m̂_t, Σ̂_t)` of the next residual, scores
//! the residual it observed, and the predictor appends it to the cycle's
//! history. For the MVGP `Σ̂_t = Ω̂_t Σ`; for the i.i.d. model `Ω̂_t = 1`
//! and `Σ = Σ_1`; for the phase-indexed model `Ω̂_t = 1` and `Σ` that of
//! frame `t`'s phase. Every model hands out its predictor with
//! `one_step(&OneStepConfig)`.

use faer::Mat;

use crate::error::{GpError, Result};

/// Which of the current cycle's earlier residuals the MVGP conditions on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Window {
    /// All earlier frames of the cycle (exact; a frame costs `O(t J)`).
    All,
    /// The last `w` frames (a frame costs `O(w J)`). `Last(0)` is the prior
    /// predictive `N(m(t), k'(t,t) Σ)`.
    Last(usize),
}

/// Whether the predictive variance accounts for the prior mean having been
/// estimated from the `N` training replications.
///
/// With `M̂` the empirical mean of `N` replications of `MN(M, K', Σ)`, a new
/// cycle satisfies `R − M̂ ~ MN(0, (1 + 1/N) K', Σ)`: the one-step weights are
/// unchanged and `Ω̂` grows by `1 + 1/N`. Ignoring it inflates `g_t` by that
/// factor and, for `N = 10`, `J = 6`, roughly doubles the false-alarm rate at
/// `α = 0.005`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MeanUncertainty {
    /// Scale `Ω̂` by `1 + 1/N` when the model's mean is the empirical mean of
    /// its `N` training replications (no effect otherwise).
    #[default]
    Include,
    /// Use `Ω̂` as the paper writes it, treating `M̂` as the true mean. Right
    /// for data drawn from the fitted model itself.
    Ignore,
}

/// How a one-step predictor is set up: what every model's `one_step` takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct OneStepConfig {
    /// The MVGP's conditioning set (the i.i.d. and phase-indexed models do
    /// not condition on the cycle).
    pub window: Window,
    /// Whether the MVGP's `Ω̂` includes the uncertainty of an empirical mean
    /// (the phase-indexed model's spread always includes it, the i.i.d.
    /// model's never).
    pub mean_uncertainty: MeanUncertainty,
    /// Frames allowed past the model's grid of `T` frames (the MVGP) or its
    /// last phase (the phase-indexed model), for cycles a few frames longer
    /// than the training ones; there the prior mean holds its last value
    /// `m(T − 1)`. Ignored by the i.i.d. model, which has no grid.
    pub extra_frames: usize,
}

impl Default for OneStepConfig {
    /// All earlier frames, mean uncertainty included, no frames past the grid.
    fn default() -> Self {
        Self { window: Window::All, mean_uncertainty: MeanUncertainty::Include, extra_frames: 0 }
    }
}

/// The predictive distribution of one frame: `N(mean, omega · sigma)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The frame predicted (0-based within the cycle).
    pub frame: usize,
    /// `m̂`.
    pub mean: Vec<f64>,
    /// `Ω̂`, the scalar predictive variance factor.
    pub omega: f64,
    /// `Σ` (`J × J`).
    pub sigma: Mat<f64>,
}

impl Prediction {
    /// `Σ̂ = Ω̂ Σ`.
    pub fn covariance(&self) -> Mat<f64> {
        let mut c = self.sigma.clone();
        c *= faer::Scale(self.omega);
        c
    }
}

/// What a predictor reports about one observed frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameScore {
    /// The frame scored.
    pub frame: usize,
    /// The Mahalanobis statistic `g_t = (r − m̂)ᵀ Σ⁻¹ (r − m̂) / Ω̂`,
    /// `χ²_J` under the model.
    pub mahalanobis: f64,
    /// `½ log|Σ̂_t|`, this frame's log-VOL term.
    pub half_log_det: f64,
    /// `½ log|2π Σ̂_t| + ½ g_t`, this frame's NLL term.
    pub nll: f64,
}

/// What of a predictor changes from frame to frame: the frame it is at, how many frames
/// before it were observed in a row, and the residuals it conditions on. With the fitted
/// model it came from, this is the whole predictor (what a checkpoint of a stream saves).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PredictorState {
    /// The frame the next step scores.
    pub frame: usize,
    /// Consecutive frames observed right before `frame`.
    pub observed: usize,
    /// The predictor's history of centred residuals, in its own layout (empty for the
    /// models that do not condition on the cycle).
    pub history: Vec<f64>,
}

impl PredictorState {
    /// The refusal of this state by a predictor of `horizon` (`None`: none)
    /// and `expected_history` history values.
    pub(crate) fn mismatch(&self, horizon: Option<usize>, expected_history: usize) -> GpError {
        GpError::StateMismatch {
            frame: self.frame,
            observed: self.observed,
            history: self.history.len(),
            horizon,
            expected_history,
        }
    }
}

/// A stateful one-step-ahead predictor for one cycle at a time.
pub trait OneStepPredictor: Send {
    /// Number of joints `J`.
    fn joints(&self) -> usize;

    /// The frame the next [`OneStepPredictor::step`] will score.
    fn next_frame(&self) -> usize;

    /// Forgets the current cycle; the next frame is frame 0 of a new one.
    fn reset(&mut self);

    /// The predictive distribution of the next frame.
    ///
    /// # Errors
    /// [`crate::GpError::FrameOutOfRange`] past the predictor's horizon.
    fn predict(&self) -> Result<Prediction>;

    /// Scores `residual` as the next frame, then appends it to the history.
    ///
    /// # Errors
    /// [`crate::GpError::DimensionMismatch`] for a residual of the wrong
    /// length, [`crate::GpError::FrameOutOfRange`] past the horizon. On error
    /// the history is unchanged.
    fn step(&mut self, residual: &[f64]) -> Result<FrameScore>;

    /// Advances one frame without an observation (an occluded or lost frame):
    /// later predictions condition only on the frames observed after it,
    /// which keeps them honest (wider) instead of imputing a value.
    ///
    /// # Errors
    /// [`crate::GpError::FrameOutOfRange`] past the horizon.
    fn skip(&mut self) -> Result<()>;

    /// The state that changes from frame to frame.
    fn state(&self) -> PredictorState;

    /// Continues from `state`, taken from a predictor of the same model and configuration.
    ///
    /// # Errors
    /// [`GpError::StateMismatch`] if `state` cannot be this predictor's (a history of
    /// another size, a frame past the horizon); the predictor is then unchanged.
    fn restore(&mut self, state: PredictorState) -> Result<()>;
}

/// A fitted residual model that hands out one-step predictors.
pub trait ResidualModel {
    /// Number of joints `J`.
    fn joints(&self) -> usize;

    /// A predictor for a new cycle.
    ///
    /// # Errors
    /// Numerical failure while precomputing the predictive weights.
    fn predictor(&self, config: &OneStepConfig) -> Result<Box<dyn OneStepPredictor>>;
}

/// `Σ` as a lower Cholesky factor in row-major order, with `log|Σ|`, used by
/// both predictors to compute `(r − m̂)ᵀ Σ⁻¹ (r − m̂)` in `O(J²)`.
#[derive(Debug, Clone)]
pub(crate) struct SigmaFactor {
    pub(crate) l: Vec<f64>,
    pub(crate) j: usize,
    pub(crate) log_det: f64,
}

impl SigmaFactor {
    /// Factors `sigma`, called `what` in a [`GpError::NotPositiveDefinite`].
    pub(crate) fn new(sigma: &Mat<f64>, what: &'static str) -> Result<Self> {
        let ch = crate::cholesky::JitteredCholesky::factor(sigma.as_ref(), what, &crate::likelihood::NO_JITTER)?;
        let j = sigma.nrows();
        let l = ch.l();
        let mut flat = vec![0.0; j * j];
        for r in 0..j {
            for c in 0..=r {
                flat[r * j + c] = l[(r, c)];
            }
        }
        Ok(Self { l: flat, j, log_det: ch.log_det() })
    }

    /// `eᵀ Σ⁻¹ e`, by forward substitution in place on `e`.
    #[inline]
    pub(crate) fn quadratic_in_place(&self, e: &mut [f64]) -> f64 {
        let j = self.j;
        let mut q = 0.0;
        for r in 0..j {
            let row = &self.l[r * j..r * j + r + 1];
            let mut s = e[r];
            for c in 0..r {
                s -= row[c] * e[c];
            }
            let y = s / row[r];
            e[r] = y;
            q += y * y;
        }
        q
    }

    /// The frame's score given `g_t` and `Ω̂`.
    #[inline]
    pub(crate) fn score(&self, frame: usize, g: f64, omega: f64) -> FrameScore {
        let jf = self.j as f64;
        let half_log_det = 0.5 * (jf * omega.ln() + self.log_det);
        FrameScore {
            frame,
            mahalanobis: g,
            half_log_det,
            nll: 0.5 * jf * (2.0 * std::f64::consts::PI).ln() + half_log_det + 0.5 * g,
        }
    }
}
