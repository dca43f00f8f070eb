//! The fitted matrix-variate GP `MGP(m, k', Σ)` on a time grid.

use faer::Mat;

use crate::cholesky::{JitterPolicy, JitteredCholesky};
use crate::data::{Centered, MeanSource};
use crate::dense::RowMajor;
use crate::error::{GpError, Result};
use crate::grid::TimeGrid;
use crate::kernel::{KernelFamily, NoisyKernel};
use crate::likelihood::{Hyperparameters, NO_JITTER, profiled_log_likelihood};
use crate::matrix_normal::MatrixNormal;
use crate::toeplitz::toeplitz;

/// Which estimate of `Σ` the fitted model keeps.
///
/// Both share the same kernel parameters: with the empirical mean, the
/// restricted likelihood of the `N − 1` contrasts is the full likelihood
/// times `(N − 1)/N` plus a constant, so the argmax in `θ` is the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SigmaEstimate {
    /// `Σ̂ = S / (NT)`, the paper's maximum-likelihood estimate.
    #[default]
    MaximumLikelihood,
    /// `Σ̂ = S / ((N − 1) T)` when the mean is the empirical mean of the same
    /// replications (unbiased, the restricted-likelihood estimate); the same
    /// as `MaximumLikelihood` for a given mean.
    Unbiased,
}

/// How the fit went.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FitReport {
    /// Where the optimiser started.
    pub initial: Hyperparameters,
    /// L-BFGS iterations.
    pub iterations: u64,
    /// Likelihood evaluations (each one factorisation of `K'`, see
    /// [`crate::LikelihoodMethod`]).
    pub evaluations: usize,
    /// argmin's termination status, as text.
    pub termination: String,
    /// Jitter added to `K'` at the optimum (zero if none).
    pub jitter: f64,
    /// `(∂L/∂log ℓ, ∂L/∂log σ²)` at the optimum.
    pub gradient: [f64; 2],
    /// The likelihood path taken at the optimum (`Levinson`, or `Dense` for
    /// the reference or a fallback); `Auto` in reports saved before it was
    /// recorded.
    #[cfg_attr(feature = "serde", serde(default))]
    pub method: crate::LikelihoodMethod,
}

/// Everything that defines an MVGP known in advance, by name: what
/// [`Mvgp::new`] takes.
#[derive(Debug, Clone, PartialEq)]
pub struct MvgpParameters {
    /// The kernel family.
    pub family: KernelFamily,
    /// `(ℓ, σ²)` under the unit-signal-variance convention, `ℓ` in units of
    /// `step`.
    pub hyperparameters: Hyperparameters,
    /// Spacing of the time grid (1: the length scale is in frames).
    pub step: f64,
    /// The prior mean `M` (`T × J`, one row per frame, `T ≥ 1`).
    pub mean: Mat<f64>,
    /// The output covariance `Σ` (`J × J`, positive definite).
    pub sigma: Mat<f64>,
}

/// A matrix-variate GP on a regular grid of `T` frames with `J` outputs:
/// `R ~ MN(M, K', Σ)`, `K' = K_corr(ℓ) + σ² I` (unit signal variance, see
/// the crate docs' [conventions](crate#conventions) for the scale).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Mvgp {
    family: KernelFamily,
    hyper: Hyperparameters,
    grid: TimeGrid,
    mean: RowMajor,
    sigma: RowMajor,
    replications: usize,
    mean_source: MeanSource,
    sigma_estimate: SigmaEstimate,
    log_likelihood: Option<f64>,
    report: Option<FitReport>,
}

impl Mvgp {
    /// An MVGP with known parameters (e.g. to sample from, or loaded from
    /// elsewhere); see [`MvgpParameters`].
    ///
    /// # Errors
    /// [`GpError::InvalidSetting`] for a parameter that is not finite and
    /// positive, [`GpError::TooFewFrames`] for a mean of no rows,
    /// [`GpError::ShapeMismatch`] for a `sigma` that is not `J × J`,
    /// [`GpError::NotPositiveDefinite`] if `sigma` is not positive definite.
    pub fn new(parameters: MvgpParameters) -> Result<Self> {
        let MvgpParameters { family, hyperparameters: hyper, step, mean, sigma } = parameters;
        for (name, v) in
            [("length_scale", hyper.length_scale), ("noise_variance", hyper.noise_variance), ("step", step)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(GpError::InvalidSetting { name, value: v, reason: "must be finite and positive" });
            }
        }
        let j = mean.ncols();
        if mean.nrows() == 0 {
            return Err(GpError::TooFewFrames { got: 0, need: 1 });
        }
        if (sigma.nrows(), sigma.ncols()) != (j, j) {
            return Err(GpError::ShapeMismatch {
                what: "Sigma (J x J, J the mean's columns)",
                expected: (j, j),
                got: (sigma.nrows(), sigma.ncols()),
            });
        }
        JitteredCholesky::factor(sigma.as_ref(), "Sigma", &NO_JITTER)?;
        Ok(Self {
            family,
            hyper,
            grid: TimeGrid::new(mean.nrows(), step),
            mean: RowMajor::from_mat(mean.as_ref()),
            sigma: RowMajor::from_mat(sigma.as_ref()),
            replications: 0,
            mean_source: MeanSource::Given,
            sigma_estimate: SigmaEstimate::MaximumLikelihood,
            log_likelihood: None,
            report: None,
        })
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_fit(
        family: KernelFamily,
        hyper: Hyperparameters,
        grid: TimeGrid,
        data: &Centered,
        sigma: Mat<f64>,
        sigma_estimate: SigmaEstimate,
        log_likelihood: f64,
        report: FitReport,
    ) -> Result<Self> {
        Ok(Self {
            family,
            hyper,
            grid,
            mean: RowMajor::from_mat(data.mean().as_ref()),
            sigma: RowMajor::from_mat(sigma.as_ref()),
            replications: data.replications(),
            mean_source: data.source(),
            sigma_estimate,
            log_likelihood: Some(log_likelihood),
            report: Some(report),
        })
    }

    /// The kernel family.
    pub fn family(&self) -> KernelFamily {
        self.family
    }

    /// `(ℓ, σ²)` under the unit-signal-variance convention.
    pub fn hyperparameters(&self) -> Hyperparameters {
        self.hyper
    }

    /// The noisy kernel `k' = k_corr + σ² δ`.
    pub fn kernel(&self) -> NoisyKernel {
        self.hyper.kernel(self.family)
    }

    /// The time grid.
    pub fn grid(&self) -> TimeGrid {
        self.grid
    }

    /// Number of frames `T`.
    pub fn frames(&self) -> usize {
        self.grid.frames
    }

    /// Number of outputs (joints) `J`.
    pub fn joints(&self) -> usize {
        self.sigma.rows
    }

    /// The prior mean `M` (`T × J`).
    pub fn mean(&self) -> Mat<f64> {
        self.mean.to_mat()
    }

    /// Row `t` of the prior mean, `m(t)`.
    ///
    /// # Panics
    /// If `t >= T`.
    #[track_caller]
    pub fn mean_at(&self, t: usize) -> &[f64] {
        assert!(t < self.frames(), "frame {t} is past the grid of {} frames", self.frames());
        self.mean.row(t)
    }

    /// The output covariance `Σ` (`J × J`).
    pub fn sigma(&self) -> Mat<f64> {
        self.sigma.to_mat()
    }

    /// Which `Σ` estimate this is.
    pub fn sigma_estimate(&self) -> SigmaEstimate {
        self.sigma_estimate
    }

    /// Where the prior mean came from.
    pub fn mean_source(&self) -> MeanSource {
        self.mean_source
    }

    /// Number of training replications (0 for a model built with [`Mvgp::new`]).
    pub fn replications(&self) -> usize {
        self.replications
    }

    /// The maximised log-likelihood of the training data (`None` if not fitted).
    pub fn log_likelihood(&self) -> Option<f64> {
        self.log_likelihood
    }

    /// The optimiser's report (`None` if not fitted).
    pub fn report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }

    /// `K'` on the grid (`T × T`).
    pub fn gram(&self) -> Mat<f64> {
        let k = self.kernel();
        let col: Vec<f64> = (0..self.frames()).map(|i| k.kernel.at_distance(i as f64 * self.grid.step)).collect();
        let mut g = toeplitz(&col);
        for i in 0..self.frames() {
            g[(i, i)] += k.noise_variance;
        }
        g
    }

    /// The distribution of one replication, `MN(M, K', Σ)`.
    ///
    /// # Errors
    /// [`GpError::NotPositiveDefinite`] if `K'` cannot be factorised with the
    /// default jitter policy.
    pub fn distribution(&self) -> Result<MatrixNormal> {
        let k = JitteredCholesky::factor(self.gram().as_ref(), "K'", &JitterPolicy::default())?;
        let s = JitteredCholesky::factor(self.sigma().as_ref(), "Sigma", &NO_JITTER)?;
        Ok(MatrixNormal::from_factors(self.mean(), k, s))
    }

    /// The model refitted on `replications` with its kernel held: the prior
    /// mean re-estimated as their per-frame mean and `Σ` in closed form at
    /// this model's length scale and noise variance (one factorisation of
    /// `K'`, no optimisation). For bootstraps: the two kernel parameters are
    /// estimated from every frame of every cycle and change little between
    /// refits, while the mean and `Σ` carry most of a refit's error.
    ///
    /// # Errors
    /// As [`crate::Centered::empirical`] and [`profiled_log_likelihood`];
    /// [`GpError::ShapeMismatch`] if the replications have another number of
    /// frames or joints.
    pub fn with_kernel_held(&self, replications: &[Mat<f64>]) -> Result<Self> {
        let data = Centered::empirical(replications)?;
        if data.frames() != self.frames() || data.joints() != self.joints() {
            return Err(GpError::ShapeMismatch {
                what: "the replications refitting the model (frames x joints)",
                expected: (self.frames(), self.joints()),
                got: (data.frames(), data.joints()),
            });
        }
        let at = profiled_log_likelihood(&data, self.family, self.grid.step, self.hyper, &JitterPolicy::default())?;
        let n = data.replications() as f64;
        let factor = match (self.sigma_estimate, data.source()) {
            (SigmaEstimate::Unbiased, MeanSource::Empirical) => n / (n - 1.0),
            _ => 1.0,
        };
        let mut sigma = at.sigma.clone();
        sigma *= faer::Scale(factor);
        JitteredCholesky::factor(sigma.as_ref(), "Sigma", &NO_JITTER)?;
        let report = FitReport {
            initial: self.hyper,
            iterations: 0,
            evaluations: 1,
            termination: "kernel held".into(),
            jitter: at.jitter,
            gradient: at.gradient,
            method: at.method,
        };
        Self::from_fit(self.family, self.hyper, self.grid, &data, sigma, self.sigma_estimate, at.log_likelihood, report)
    }

    /// The profiled log-likelihood of `data` under this model's kernel
    /// parameters (with `Σ` re-estimated from `data`), and its gradient.
    ///
    /// # Errors
    /// As [`profiled_log_likelihood`].
    pub fn profiled_log_likelihood(&self, data: &Centered) -> Result<crate::likelihood::ProfiledLikelihood> {
        profiled_log_likelihood(data, self.family, self.grid.step, self.hyper, &JitterPolicy::default())
    }
}
