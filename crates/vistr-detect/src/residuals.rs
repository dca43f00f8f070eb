//! The residual model: the MVGP of the paper or the i.i.d. Gaussian baseline,
//! behind `vistr-gp`'s one-step predictive interface.

use faer::Mat;
use faer::linalg::solvers::DenseSolveCore;
use serde::{Deserialize, Serialize};
use vistr_gp::{IidGaussian, Mvgp, MvgpSettings, OneStepConfig, OneStepPredictor, ResidualModel};

use crate::error::{DetectError, Result};

/// Which residual model to fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ResidualKind {
    /// The matrix-variate Gaussian process (ViSTR-GP).
    #[default]
    Mvgp,
    /// One Gaussian for every frame (the paper's baselines).
    Iid,
}

impl ResidualKind {
    /// As `vistr fit --residuals` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mvgp => "mvgp",
            Self::Iid => "iid",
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
}

impl Residuals {
    /// Fits `kind` to replications on one grid (`T x J` each).
    ///
    /// # Errors
    /// As [`vistr_gp::CheckedMvgpSettings::fit`] and [`IidGaussian::fit`].
    pub fn fit(
        kind: ResidualKind,
        replications: &[Mat<f64>],
        settings: &MvgpSettings,
        config: OneStepConfig,
    ) -> Result<Self> {
        Ok(match kind {
            ResidualKind::Mvgp => Self::Mvgp { model: settings.check()?.fit(replications)?, config },
            ResidualKind::Iid => Self::Iid(IidGaussian::fit(replications)?),
        })
    }

    /// Which kind this is.
    pub fn kind(&self) -> ResidualKind {
        match self {
            Self::Mvgp { .. } => ResidualKind::Mvgp,
            Self::Iid(_) => ResidualKind::Iid,
        }
    }

    /// The number of joints `J`.
    pub fn joints(&self) -> usize {
        match self {
            Self::Mvgp { model, .. } => model.joints(),
            Self::Iid(m) => ResidualModel::joints(m),
        }
    }

    /// `Σ` (MVGP) or `Σ_1` (i.i.d.): the predictive covariance is `Ω̂ Σ`.
    pub fn sigma(&self) -> Mat<f64> {
        match self {
            Self::Mvgp { model, .. } => model.sigma(),
            Self::Iid(m) => m.sigma(),
        }
    }

    /// `Σ⁻¹`, `J x J` row-major.
    ///
    /// # Errors
    /// [`DetectError::InvalidData`] if `Σ` is not positive definite.
    pub fn sigma_inverse(&self) -> Result<Vec<f64>> {
        let sigma = self.sigma();
        let j = sigma.nrows();
        let inverse = sigma
            .llt(faer::Side::Lower)
            .map_err(|_| DetectError::InvalidData("Sigma is not positive definite".into()))?
            .inverse();
        Ok((0..j * j).map(|k| inverse[(k / j, k % j)]).collect())
    }

    /// A one-step predictor for a new cycle.
    ///
    /// # Errors
    /// Numerical failure while precomputing the predictive weights.
    pub fn predictor(&self) -> Result<Box<dyn OneStepPredictor>> {
        Ok(match self {
            Self::Mvgp { model, config } => model.predictor(config)?,
            Self::Iid(m) => m.predictor(&OneStepConfig::default())?,
        })
    }

    /// A predictor to clone for every new stream: the MVGP's weights are
    /// precomputed once (an `O(w³)` step) and shared by the clones.
    ///
    /// # Errors
    /// As [`Residuals::predictor`].
    pub fn prototype(&self) -> Result<Prototype> {
        Ok(match self {
            Self::Mvgp { model, config } => Prototype::Mvgp(model.one_step(config)?),
            Self::Iid(m) => Prototype::Iid(m.one_step()?),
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
        }
    }
}

/// A fresh one-step predictor, cheap to clone.
#[derive(Clone, Debug)]
pub enum Prototype {
    /// The MVGP's (its weight table is shared between clones).
    Mvgp(vistr_gp::MvgpPredictor),
    /// The i.i.d. model's.
    Iid(vistr_gp::IidPredictor),
}

impl Prototype {
    /// A predictor at frame 0 of a new cycle.
    pub fn fresh(&self) -> Box<dyn OneStepPredictor> {
        let mut p: Box<dyn OneStepPredictor> = match self {
            Self::Mvgp(p) => Box::new(p.clone()),
            Self::Iid(p) => Box::new(p.clone()),
        };
        p.reset();
        p
    }
}
