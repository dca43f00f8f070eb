//! Maximum-likelihood fit of the MVGP: settings, checking, L-BFGS.
//!
//! The optimiser works on `θ = (log ℓ, log σ²)` and minimises the profiled
//! negative log-likelihood divided by `NTJ` (a per-entry value of order one,
//! so tolerances and the first step do not depend on the data size). `Σ` is
//! recovered in closed form at the optimum.

use std::sync::Mutex;

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use faer::Mat;

use crate::cholesky::JitterPolicy;
use crate::data::{Centered, MeanSource};
use crate::error::{GpError, Result};
use crate::grid::TimeGrid;
use crate::kernel::KernelFamily;
use crate::likelihood::{Hyperparameters, ProfiledLikelihood, profiled_log_likelihood};
use crate::model::{FitReport, Mvgp};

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

/// Settings of an MVGP fit.
#[derive(Debug, Clone, PartialEq)]
pub struct MvgpSettings {
    /// The kernel family (the paper uses the squared exponential).
    pub family: KernelFamily,
    /// Spacing of the time grid (1 = length scale in frames).
    pub step: f64,
    /// Which `Σ` estimate to keep.
    pub sigma_estimate: SigmaEstimate,
    /// Starting point; `None` derives one from the residuals' autocorrelation.
    pub initial: Option<Hyperparameters>,
    /// Maximum L-BFGS iterations.
    pub max_iters: u64,
    /// Stop when the gradient norm of the per-entry objective is below this.
    pub gradient_tolerance: f64,
    /// Stop when the per-entry objective changes by less than this.
    pub cost_tolerance: f64,
    /// L-BFGS history length.
    pub memory: usize,
    /// Jitter policy for the Cholesky of `K'`.
    pub jitter: JitterPolicy,
}

impl Default for MvgpSettings {
    fn default() -> Self {
        Self {
            family: KernelFamily::SquaredExponential,
            step: 1.0,
            sigma_estimate: SigmaEstimate::MaximumLikelihood,
            initial: None,
            max_iters: 100,
            gradient_tolerance: 1e-7,
            cost_tolerance: 1e-12,
            memory: 7,
            jitter: JitterPolicy::default(),
        }
    }
}

/// Settings that passed [`MvgpSettings::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedMvgpSettings(MvgpSettings);

fn positive(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(GpError::InvalidSetting { name, reason: "must be finite and positive", value: v.to_string() })
    }
}

impl MvgpSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`GpError::InvalidSetting`] naming the first bad field.
    pub fn check(&self) -> Result<CheckedMvgpSettings> {
        positive("step", self.step)?;
        positive("gradient_tolerance", self.gradient_tolerance)?;
        positive("cost_tolerance", self.cost_tolerance)?;
        if let Some(h) = self.initial {
            positive("initial.length_scale", h.length_scale)?;
            positive("initial.noise_variance", h.noise_variance)?;
        }
        if self.max_iters == 0 {
            return Err(GpError::InvalidSetting { name: "max_iters", reason: "must be at least 1", value: "0".into() });
        }
        if self.memory == 0 {
            return Err(GpError::InvalidSetting { name: "memory", reason: "must be at least 1", value: "0".into() });
        }
        self.jitter.check()?;
        Ok(CheckedMvgpSettings(self.clone()))
    }
}

impl CheckedMvgpSettings {
    /// The settings.
    pub fn settings(&self) -> &MvgpSettings {
        &self.0
    }

    /// Fits to replications (`T × J` each, already on one grid) centred on
    /// their per-frame empirical mean (the paper's prior mean).
    ///
    /// # Errors
    /// [`GpError::InvalidData`] for unusable data (see [`Centered::empirical`]),
    /// numerical errors from the likelihood at the starting point.
    pub fn fit(&self, replications: &[Mat<f64>]) -> Result<Mvgp> {
        self.fit_centered(&Centered::empirical(replications)?)
    }

    /// Fits to replications already centred on a prior mean.
    ///
    /// # Errors
    /// As [`CheckedMvgpSettings::fit`].
    pub fn fit_centered(&self, data: &Centered) -> Result<Mvgp> {
        let s = &self.0;
        let start = s.initial.unwrap_or_else(|| initial_guess(data, s.family, s.step));
        let objective = Objective {
            data,
            family: s.family,
            step: s.step,
            jitter: s.jitter,
            scale: 1.0 / (data.replications() * data.frames() * data.joints()) as f64,
            cache: Mutex::new(None),
            evaluations: Mutex::new(0),
        };
        // The starting point must be usable: report its error as is.
        objective.evaluate(&start.to_log())?;

        let linesearch = MoreThuenteLineSearch::new();
        let solver = LBFGS::new(linesearch, s.memory)
            .with_tolerance_grad(s.gradient_tolerance)
            .and_then(|l| l.with_tolerance_cost(s.cost_tolerance))
            .map_err(|e| GpError::Optimiser(e.to_string()))?;
        let result = Executor::new(&objective, solver)
            .configure(|state| state.param(start.to_log().to_vec()).max_iters(s.max_iters))
            .run()
            .map_err(|e| GpError::Optimiser(e.to_string()))?;
        let state = result.state();
        let best =
            state.get_best_param().cloned().ok_or_else(|| GpError::Optimiser("no parameter was evaluated".into()))?;
        let iterations = state.get_iter();
        let termination = state.get_termination_status().to_string();
        let theta = [best[0], best[1]];
        let at_best = objective.evaluate(&theta)?;
        let hyper = Hyperparameters::from_log(theta);
        let n = data.replications() as f64;
        let factor = match (s.sigma_estimate, data.source()) {
            (SigmaEstimate::Unbiased, MeanSource::Empirical) => n / (n - 1.0),
            _ => 1.0,
        };
        let mut sigma = at_best.sigma.clone();
        sigma *= faer::Scale(factor);
        let evaluations =
            *objective.evaluations.lock().map_err(|_| GpError::Optimiser("evaluation counter poisoned".into()))?;
        let report = FitReport {
            initial: start,
            iterations,
            evaluations,
            termination,
            jitter: at_best.jitter,
            gradient: at_best.gradient,
        };
        Mvgp::from_fit(
            s.family,
            hyper,
            TimeGrid::new(data.frames(), s.step),
            data,
            sigma,
            s.sigma_estimate,
            at_best.log_likelihood,
            report,
        )
    }
}

/// A starting point from the pooled autocorrelation of the centred residuals.
///
/// With unit signal variance, lag-one correlation `ρ(1) ≈ 1 / (1 + σ²)` gives
/// the noise; the length scale is the lag where `ρ(k) / ρ(1)` falls below
/// 0.55 (every family here is near 0.5–0.6 at `τ = ℓ`).
pub(crate) fn initial_guess(data: &Centered, _family: KernelFamily, step: f64) -> Hyperparameters {
    let d = &data.stacked;
    let t = d.nrows();
    let max_lag = (t / 2).max(2);
    let mut acf = vec![0.0; max_lag + 1];
    for c in 0..d.ncols() {
        let col = d.col(c);
        for (k, a) in acf.iter_mut().enumerate() {
            let mut s = 0.0;
            for i in 0..t - k {
                s += col[i] * col[i + k];
            }
            *a += s / (t - k) as f64;
        }
    }
    if acf[0] <= 0.0 {
        return Hyperparameters { length_scale: step, noise_variance: 1.0 };
    }
    let rho1 = acf[1] / acf[0];
    if rho1 <= 0.05 {
        return Hyperparameters { length_scale: step, noise_variance: 10.0 };
    }
    let noise_variance = (1.0 / rho1 - 1.0).clamp(1e-4, 10.0);
    let mut lag = max_lag as f64;
    for k in 2..=max_lag {
        let r = acf[k] / acf[1];
        if r < 0.55 {
            let prev = acf[k - 1] / acf[1];
            // Linear interpolation between lags k − 1 and k.
            lag = (k - 1) as f64 + (prev - 0.55) / (prev - r);
            break;
        }
    }
    Hyperparameters { length_scale: lag.max(1.0) * step, noise_variance }
}

/// The argmin problem: per-entry negative profiled log-likelihood.
struct Objective<'a> {
    data: &'a Centered,
    family: KernelFamily,
    step: f64,
    jitter: JitterPolicy,
    scale: f64,
    /// Cost and gradient are asked for separately at the same point.
    cache: Mutex<Option<([f64; 2], ProfiledLikelihood)>>,
    evaluations: Mutex<usize>,
}

impl Objective<'_> {
    fn evaluate(&self, theta: &[f64; 2]) -> Result<ProfiledLikelihood> {
        if let Ok(cache) = self.cache.lock()
            && let Some((at, value)) = cache.as_ref()
            && at.iter().zip(theta).all(|(a, b)| a.to_bits() == b.to_bits())
        {
            return Ok(value.clone());
        }
        if theta.iter().any(|v| !v.is_finite() || v.abs() > 50.0) {
            return Err(GpError::NonFinite {
                what: "log-parameter proposed by the optimiser",
                value: theta[0].abs().max(theta[1].abs()),
            });
        }
        let value = profiled_log_likelihood(
            self.data,
            self.family,
            self.step,
            Hyperparameters::from_log(*theta),
            &self.jitter,
        )?;
        if let Ok(mut n) = self.evaluations.lock() {
            *n += 1;
        }
        if let Ok(mut cache) = self.cache.lock() {
            *cache = Some((*theta, value.clone()));
        }
        Ok(value)
    }

    fn theta(p: &[f64]) -> std::result::Result<[f64; 2], argmin::core::Error> {
        match p {
            [a, b] => Ok([*a, *b]),
            _ => Err(argmin::core::Error::msg(format!("expected 2 parameters, got {}", p.len()))),
        }
    }
}

impl CostFunction for &Objective<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, argmin::core::Error> {
        let v = self.evaluate(&Objective::theta(p)?)?;
        Ok(-v.log_likelihood * self.scale)
    }
}

impl Gradient for &Objective<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, p: &Self::Param) -> std::result::Result<Vec<f64>, argmin::core::Error> {
        let v = self.evaluate(&Objective::theta(p)?)?;
        Ok(v.gradient.iter().map(|g| -g * self.scale).collect())
    }
}
