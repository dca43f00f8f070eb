//! The residual model: the MVGP of the paper, the i.i.d. Gaussian baseline,
//! or the phase-indexed Gaussian, behind `vistr-gp`'s one-step predictive
//! interface.

use std::sync::Arc;

use faer::Mat;
use faer::linalg::solvers::DenseSolveCore;
use serde::{Deserialize, Serialize};
use vistr_gp::gaussian::{IidGaussian, IidSettings, PhaseIndexed};
use vistr_gp::{Mvgp, OneStepConfig, ResidualModel};

use crate::error::{FitDataError, Result};
use crate::predictor::ResidualPredictor;
use crate::settings::ResidualSettings;

/// A fitted residual model with the one-step configuration it is used with.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Residuals {
    /// The MVGP and how its one-step predictor conditions.
    Mvgp {
        /// The fitted process.
        model: Mvgp,
        /// Window, mean uncertainty, frames allowed past the grid.
        config: OneStepConfig,
    },
    /// The i.i.d. baseline.
    Iid(IidGaussian),
    /// The phase-indexed model and the frames it may score past its last phase.
    Phase {
        /// The fitted per-phase means and spreads.
        model: PhaseIndexed,
        /// Frames allowed past the last phase (the last phase's distribution holds).
        extra_frames: usize,
    },
}

/// What [`Residuals::fit`] needs to fit any model.
#[derive(Clone, Copy, Debug)]
pub struct ResidualFit<'a> {
    /// The cycles on one grid of `T` frames (MVGP, i.i.d.).
    pub unified: &'a [Mat<f64>],
    /// The cycles at their own lengths (phase-indexed).
    pub cycles: &'a [Mat<f64>],
    /// Frames a stream may score past the grid's `T`.
    pub extra_frames: usize,
}

impl Residuals {
    /// Fits the model `settings` name to nominal cycles of residuals.
    ///
    /// # Errors
    /// As [`vistr_gp::CheckedMvgpSettings::fit`],
    /// [`vistr_gp::gaussian::CheckedIidSettings::fit`] and
    /// [`vistr_gp::gaussian::CheckedPhaseSettings::fit`], and the settings' `check`.
    pub fn fit(settings: &ResidualSettings, data: ResidualFit<'_>) -> Result<Self> {
        let config = settings.one_step(data.extra_frames);
        Ok(match settings {
            ResidualSettings::Mvgp { fit, .. } => Self::Mvgp { model: fit.check()?.fit(data.unified)?, config },
            ResidualSettings::Iid => Self::Iid(IidSettings::default().check()?.fit(data.unified)?),
            ResidualSettings::Phase { fit, .. } => {
                let model = fit.check()?.fit(data.cycles)?;
                let longest = data.unified.first().map_or(0, |r| r.nrows()) + data.extra_frames;
                Self::Phase { extra_frames: longest.saturating_sub(model.phases()), model }
            }
        })
    }

    /// As `vistr fit --residuals` spells it: `mvgp`, `iid` or `phase`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mvgp { .. } => "mvgp",
            Self::Iid(_) => "iid",
            Self::Phase { .. } => "phase",
        }
    }

    /// The number of joints `J`.
    pub fn joints(&self) -> usize {
        match self {
            Self::Mvgp { model, .. } => model.joints(),
            Self::Iid(m) => ResidualModel::joints(m),
            Self::Phase { model, .. } => ResidualModel::joints(model),
        }
    }

    /// `Σ` (MVGP) or `Σ_1` (i.i.d.): the predictive covariance is `Ω̂ Σ`.
    /// For the phase-indexed model, whose covariance changes with the phase,
    /// `D̄ C D̄` with `D̄` the root-mean-square predictive sd over phases.
    pub fn sigma(&self) -> Mat<f64> {
        match self {
            Self::Mvgp { model, .. } => model.sigma(),
            Self::Iid(m) => m.sigma(),
            Self::Phase { model, .. } => {
                let j = ResidualModel::joints(model);
                let p = model.phases();
                let rms: Vec<f64> =
                    (0..j).map(|c| ((0..p).map(|t| model.sd(t)[c].powi(2)).sum::<f64>() / p as f64).sqrt()).collect();
                let c = model.correlation();
                Mat::from_fn(j, j, |a, b| rms[a] * rms[b] * c[(a, b)])
            }
        }
    }

    /// The predictive correlation matrix, the same at every frame for every
    /// kind (only the per-joint spreads change with the frame).
    pub fn correlation(&self) -> Mat<f64> {
        if let Self::Phase { model, .. } = self {
            return model.correlation();
        }
        let sigma = self.sigma();
        let j = sigma.nrows();
        Mat::from_fn(j, j, |a, b| sigma[(a, b)] / (sigma[(a, a)] * sigma[(b, b)]).sqrt())
    }

    /// The inverse of [`Residuals::correlation`], `J x J` row-major, and
    /// `½ log` of its determinant.
    ///
    /// # Errors
    /// [`FitDataError::NotPositiveDefinite`] if it is not positive definite.
    pub fn correlation_inverse(&self) -> Result<(Vec<f64>, f64)> {
        let c = self.correlation();
        let j = c.nrows();
        let not_positive_definite = |_| FitDataError::NotPositiveDefinite { what: "the residuals' correlation" };
        let factor = c.llt(faer::Side::Lower).map_err(not_positive_definite)?;
        let l = factor.L();
        let half_log_det = (0..j).map(|i| l[(i, i)].ln()).sum();
        let inverse = factor.inverse();
        Ok(((0..j * j).map(|k| inverse[(k / j, k % j)]).collect(), half_log_det))
    }

    /// The one-step predictor a stream starts from: the MVGP's weights are computed
    /// once (an `O(w³)` step) and shared by its clones.
    ///
    /// # Errors
    /// Numerical failure while precomputing the predictive weights.
    pub(crate) fn predictor(&self) -> Result<ResidualPredictor> {
        Ok(match self {
            Self::Mvgp { model, config } => ResidualPredictor::Mvgp(model.one_step(config)?),
            Self::Iid(m) => ResidualPredictor::Iid(m.one_step(&OneStepConfig::default())?),
            Self::Phase { model, .. } => ResidualPredictor::Phase(Arc::new(model.clone())),
        })
    }

    /// One line on what was fitted (angles in degrees).
    pub fn describe(&self) -> String {
        match self {
            Self::Mvgp { model, config } => {
                let h = model.hyperparameters();
                let window = match config.window {
                    vistr_gp::Window::All => "all earlier frames of the cycle".to_string(),
                    vistr_gp::Window::Last(w) => format!("the last {w} frames"),
                };
                format!(
                    "MVGP ({:?} kernel): length scale {:.2} frames, noise variance {:.4} (signal variance 1), \
                     {} replications of {} frames, conditioning on {window}",
                    model.family(),
                    h.length_scale / model.grid().step,
                    h.noise_variance,
                    model.replications(),
                    model.frames()
                )
            }
            Self::Iid(m) => format!("i.i.d. Gaussian from {} frames", m.samples()),
            Self::Phase { model, .. } => {
                let floor = model.floor().to_degrees();
                format!(
                    "phase-indexed Gaussian: mean and spread per frame of the cycle from {} replications, \
                     {} phases, spread floor {floor:.4} deg, not conditioned on the cycle's residuals",
                    model.replications(),
                    model.phases()
                )
            }
        }
    }
}
