//! The residual model: the MVGP of the paper, the i.i.d. Gaussian baseline,
//! or the phase-indexed Gaussian, behind `vistr-gp`'s one-step predictive
//! interface.

use std::sync::Arc;

use faer::Mat;
use faer::linalg::solvers::DenseSolveCore;
use serde::{Deserialize, Serialize};
use vistr_gp::gaussian::{IidGaussian, IidSettings, PhaseIndexed, PhaseSettings};
use vistr_gp::{Mvgp, MvgpSettings, OneStepConfig, ResidualModel};

use crate::error::{DetectError, Result};
use crate::predictor::ResidualPredictor;

/// Which residual model to fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ResidualKind {
    /// The matrix-variate Gaussian process (ViSTR-GP).
    #[default]
    Mvgp,
    /// One Gaussian for every frame (the paper's baselines).
    Iid,
    /// A Gaussian per phase of the cycle, not conditioned on the cycle's
    /// earlier residuals (so it does not follow a persistent deviation).
    Phase,
}

impl ResidualKind {
    /// As `vistr fit --residuals` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mvgp => "mvgp",
            Self::Iid => "iid",
            Self::Phase => "phase",
        }
    }
}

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

/// What [`Residuals::fit`] needs to fit any kind.
#[derive(Clone, Copy, Debug)]
pub struct ResidualFit<'a> {
    /// The cycles on one grid of `T` frames (MVGP, i.i.d.).
    pub unified: &'a [Mat<f64>],
    /// The cycles at their own lengths (phase-indexed).
    pub cycles: &'a [Mat<f64>],
    /// The MVGP's fit.
    pub mvgp: &'a MvgpSettings,
    /// The phase-indexed model's fit.
    pub phase: &'a PhaseSettings,
    /// The one-step configuration.
    pub config: OneStepConfig,
}

impl Residuals {
    /// Fits `kind` to nominal cycles of residuals.
    ///
    /// # Errors
    /// As [`vistr_gp::CheckedMvgpSettings::fit`],
    /// [`vistr_gp::gaussian::CheckedIidSettings::fit`] and
    /// [`vistr_gp::gaussian::CheckedPhaseSettings::fit`], and the settings' `check`.
    pub fn fit(kind: ResidualKind, data: ResidualFit<'_>) -> Result<Self> {
        Ok(match kind {
            ResidualKind::Mvgp => Self::Mvgp { model: data.mvgp.check()?.fit(data.unified)?, config: data.config },
            ResidualKind::Iid => Self::Iid(IidSettings::default().check()?.fit(data.unified)?),
            ResidualKind::Phase => {
                let model = data.phase.check()?.fit(data.cycles)?;
                let longest = data.unified.first().map_or(0, |r| r.nrows()) + data.config.extra_frames;
                Self::Phase { extra_frames: longest.saturating_sub(model.phases()), model }
            }
        })
    }

    /// Which kind this is.
    pub fn kind(&self) -> ResidualKind {
        match self {
            Self::Mvgp { .. } => ResidualKind::Mvgp,
            Self::Iid(_) => ResidualKind::Iid,
            Self::Phase { .. } => ResidualKind::Phase,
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
    /// [`DetectError::InvalidData`] if it is not positive definite.
    pub fn correlation_inverse(&self) -> Result<(Vec<f64>, f64)> {
        let c = self.correlation();
        let j = c.nrows();
        let factor =
            c.llt(faer::Side::Lower).map_err(|_| DetectError::InvalidData("Sigma is not positive definite".into()))?;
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
