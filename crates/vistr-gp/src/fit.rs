//! Maximum-likelihood fit of the MVGP: settings, checking, L-BFGS.
//!
//! The optimiser minimises the profiled negative log-likelihood divided by
//! `NTJ` (a per-entry value of order one, so tolerances do not depend on the
//! data size) over `θ = (log ℓ, log σ²)`, in coordinates scaled by the
//! approximate Fisher information at a moment-based start, so that its
//! first step is a Fisher-scoring step. `Σ` is recovered in closed form at
//! the optimum.

use std::sync::{Mutex, PoisonError};

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use faer::Mat;

use crate::cholesky::JitterPolicy;
use crate::data::{Centered, MeanSource};
use crate::error::{GpError, Result};
use crate::grid::TimeGrid;
use crate::kernel::{Kernel, KernelFamily};
use crate::likelihood::{Hyperparameters, LikelihoodMethod, ProfiledLikelihood, profiled_log_likelihood_with};
use crate::model::{FitReport, Mvgp, SigmaEstimate};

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
    /// Stop when the gradient norm of the per-entry objective, in the
    /// optimiser's information-scaled coordinates, is below this. There
    /// `½ ‖g‖²` estimates the per-entry objective still to gain and `‖g‖`
    /// the distance to the optimum, in units where the standard error of the
    /// estimate is about `1/√(NTJ)` (5e-3 at the paper's size).
    pub gradient_tolerance: f64,
    /// Stop when the per-entry objective changes by less than this.
    pub cost_tolerance: f64,
    /// L-BFGS history length.
    pub memory: usize,
    /// Jitter policy for the Cholesky of `K'`.
    pub jitter: JitterPolicy,
    /// How `K'` is factorised (Levinson–Durbin with a dense fallback by
    /// default).
    pub method: LikelihoodMethod,
}

impl Default for MvgpSettings {
    fn default() -> Self {
        Self {
            family: KernelFamily::SquaredExponential,
            step: 1.0,
            sigma_estimate: SigmaEstimate::MaximumLikelihood,
            initial: None,
            max_iters: 100,
            gradient_tolerance: 1e-6,
            cost_tolerance: 1e-12,
            memory: 7,
            jitter: JitterPolicy::default(),
            method: LikelihoodMethod::Auto,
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
        Err(GpError::InvalidSetting { name, value: v, reason: "must be finite and positive" })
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
            return Err(GpError::InvalidSetting { name: "max_iters", value: 0.0, reason: "must be at least 1" });
        }
        if self.memory == 0 {
            return Err(GpError::InvalidSetting { name: "memory", value: 0.0, reason: "must be at least 1" });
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
    /// As [`Centered::empirical`] for unusable data; numerical errors of the
    /// likelihood ([`GpError::NotPositiveDefinite`], [`GpError::NonFinite`])
    /// where the optimiser evaluates it; [`GpError::Optimiser`] for a failure
    /// of the optimiser itself.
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
        let origin = start.to_log();
        let objective = Objective {
            data,
            family: s.family,
            step: s.step,
            jitter: s.jitter,
            method: s.method,
            scale: 1.0 / (data.replications() * data.frames() * data.joints()) as f64,
            origin,
            metric: Metric::at(s.family, s.step, start, data.frames()),
            cache: Mutex::new(None),
            evaluations: Mutex::new(0),
        };
        // The starting point must be usable: report its error as is.
        objective.evaluate(&origin)?;

        let linesearch = MoreThuenteLineSearch::new();
        let solver = LBFGS::new(linesearch, s.memory)
            .with_tolerance_grad(s.gradient_tolerance)
            .and_then(|l| l.with_tolerance_cost(s.cost_tolerance))
            .map_err(optimiser_error)?;
        let result = Executor::new(&objective, solver)
            .configure(|state| state.param(vec![0.0, 0.0]).max_iters(s.max_iters))
            .run()
            .map_err(optimiser_error)?;
        let state = result.state();
        let best = state
            .get_best_param()
            .cloned()
            .ok_or_else(|| GpError::Optimiser { message: "no parameter was evaluated".into() })?;
        let iterations = state.get_iter();
        let termination = state.get_termination_status().to_string();
        let theta = objective.theta(&Objective::coordinates(&best).map_err(optimiser_error)?);
        let at_best = objective.evaluate(&theta)?;
        let hyper = Hyperparameters::from_log(theta);
        let n = data.replications() as f64;
        let factor = match (s.sigma_estimate, data.source()) {
            (SigmaEstimate::Unbiased, MeanSource::Empirical) => n / (n - 1.0),
            _ => 1.0,
        };
        let mut sigma = at_best.sigma.clone();
        sigma *= faer::Scale(factor);
        // A counter poisoned by a panicking thread still holds its count.
        let evaluations = *objective.evaluations.lock().unwrap_or_else(PoisonError::into_inner);
        let report = FitReport {
            initial: start,
            iterations,
            evaluations,
            termination,
            jitter: at_best.jitter,
            method: at_best.method,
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

/// argmin's error as the crate's: the likelihood's own error where that is
/// what stopped the optimiser (it travels through argmin unchanged), else
/// argmin's message.
fn optimiser_error(error: argmin::core::Error) -> GpError {
    error.downcast::<GpError>().unwrap_or_else(|other| GpError::Optimiser { message: other.to_string() })
}

/// A starting point from the pooled autocorrelation of the centred residuals
/// (a method-of-moments fit to the correlogram).
///
/// The noise only enters lag zero, so `ρ(k) / ρ(1) = k(kΔ) / k(Δ)` for
/// `k ≥ 1`: find the (interpolated) lag `τ` where the ratio falls to 0.55 and
/// the length scale at which the family's correlation has that ratio there.
/// With unit signal variance, `ρ(1) = k(Δ) / (1 + σ²)` then gives the noise.
pub(crate) fn initial_guess(data: &Centered, family: KernelFamily, step: f64) -> Hyperparameters {
    let d = &data.stacked;
    let t = d.nrows();
    let max_lag = (t / 2).max(2);
    // Pooled autocovariance at lag k, computed only as far as it is needed.
    let acf = |k: usize| -> f64 {
        let mut total = 0.0;
        for c in 0..d.ncols() {
            let col = d.col(c);
            let col = col.try_as_col_major().expect("centred data is column-major").as_slice();
            total += col[..t - k].iter().zip(&col[k..]).map(|(a, b)| a * b).sum::<f64>() / (t - k) as f64;
        }
        total
    };
    let (acf0, acf1) = (acf(0), acf(1));
    if acf0 <= 0.0 {
        return Hyperparameters { length_scale: step, noise_variance: 1.0 };
    }
    let rho1 = acf1 / acf0;
    if rho1 <= 0.05 {
        return Hyperparameters { length_scale: step, noise_variance: 10.0 };
    }
    let mut crossing = None;
    let mut prev = 1.0;
    for k in 2..=max_lag {
        let r = acf(k) / acf1;
        if r < HALF_CORRELATION {
            // Linear interpolation between lags k − 1 and k.
            crossing = Some((k - 1) as f64 + (prev - HALF_CORRELATION) / (prev - r));
            break;
        }
        prev = r;
    }
    let length_scale = match crossing {
        Some(lag) => length_scale_with_ratio(family, step, lag * step),
        None => max_lag as f64 * step,
    };
    let correlation_1 = Kernel::new(family, length_scale, 1.0).at_distance(step);
    let noise_variance = (correlation_1 / rho1 - 1.0).clamp(1e-4, 10.0);
    Hyperparameters { length_scale, noise_variance }
}

/// The correlogram ratio `ρ(k) / ρ(1)` at which [`initial_guess`] reads the
/// length scale (every family here is near 0.5–0.6 at `τ = ℓ`).
const HALF_CORRELATION: f64 = 0.55;

/// The `ℓ` with `k(τ) / k(Δ) = HALF_CORRELATION`, by bisection on `log ℓ`
/// (the ratio grows with `ℓ`); `τ` itself where the ratio cannot be matched.
fn length_scale_with_ratio(family: KernelFamily, step: f64, tau: f64) -> f64 {
    let ratio = |l: f64| {
        let k = Kernel::new(family, l, 1.0);
        k.at_distance(tau) / k.at_distance(step)
    };
    let (mut lo, mut hi) = ((0.01 * tau).ln(), (100.0 * tau).ln());
    if !(ratio(lo.exp()) < HALF_CORRELATION && ratio(hi.exp()) > HALF_CORRELATION) {
        return tau.max(step);
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ratio(mid.exp()) < HALF_CORRELATION {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp().max(step)
}

/// The optimiser's coordinates `z`, with `θ = θ₀ + R⁻¹ z` and `RᵀR` the
/// Whittle approximation of the per-entry Fisher information at the start
/// `θ₀`.
///
/// In `θ` the problem is badly scaled (the noise direction is far flatter
/// than the length-scale one, and the two are correlated), which costs
/// L-BFGS several iterations to learn; in `z` the Hessian is near the
/// identity at the optimum, so the first step is a Fisher-scoring step and
/// the rest converge superlinearly.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Metric {
    /// Upper triangular `R`, row-major.
    r: [[f64; 2]; 2],
}

impl Metric {
    const IDENTITY: Self = Self { r: [[1.0, 0.0], [0.0, 1.0]] };

    /// `R` from the Whittle information, or the identity where the
    /// approximation breaks down (a non-positive spectral density, a singular
    /// information).
    ///
    /// For a stationary series with spectral density `f(ω; θ)` and an unknown
    /// scale (which `Σ̂` absorbs), the per-entry information is half the
    /// covariance over the Fourier frequencies of `∂ log f / ∂θ`; `f` is the
    /// cosine transform of the kernel's column.
    fn at(family: KernelFamily, step: f64, h: Hyperparameters, frames: usize) -> Self {
        let kernel = Kernel::new(family, h.length_scale, 1.0);
        // Lags past which the correlation is negligible do not change f.
        let lags = (0..frames)
            .take_while(|&k| k < 2 || kernel.at_distance(k as f64 * step).abs() > 1e-30)
            .map(|k| (kernel.at_distance(k as f64 * step), kernel.d_log_length_scale(k as f64 * step)))
            .collect::<Vec<_>>();
        let cos: Vec<f64> =
            (0..frames).map(|i| (2.0 * std::f64::consts::PI * i as f64 / frames as f64).cos()).collect();
        let (mut m_len, mut m_noise, mut m_ll, mut m_ln, mut m_nn) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for j in 0..frames {
            let (mut f, mut f_len) = (h.noise_variance, 0.0);
            for (k, (c, dc)) in lags.iter().enumerate() {
                let w = if k == 0 { 1.0 } else { 2.0 * cos[(j * k) % frames] };
                f += w * c;
                f_len += w * dc;
            }
            if !(f.is_finite() && f > 0.0) {
                return Self::IDENTITY;
            }
            let (g_len, g_noise) = (f_len / f, h.noise_variance / f);
            m_len += g_len;
            m_noise += g_noise;
            m_ll += g_len * g_len;
            m_ln += g_len * g_noise;
            m_nn += g_noise * g_noise;
        }
        let n = frames as f64;
        let (m_len, m_noise) = (m_len / n, m_noise / n);
        let ll = 0.5 * (m_ll / n - m_len * m_len);
        let ln = 0.5 * (m_ln / n - m_len * m_noise);
        let nn = 0.5 * (m_nn / n - m_noise * m_noise);
        // Cholesky of [[ll, ln], [ln, nn]] = RᵀR.
        let r00 = ll.sqrt();
        let r01 = ln / r00;
        let r11 = (nn - r01 * r01).sqrt();
        if !(r00.is_finite() && r11.is_finite() && r00 > 0.0 && r11 > 1e-8 * r00) {
            return Self::IDENTITY;
        }
        Self { r: [[r00, r01], [0.0, r11]] }
    }

    /// `R⁻¹ z`.
    fn step(&self, z: [f64; 2]) -> [f64; 2] {
        let [[r00, r01], [_, r11]] = self.r;
        let b = z[1] / r11;
        [(z[0] - r01 * b) / r00, b]
    }

    /// `R⁻ᵀ g`, the gradient in `z` from the gradient in `θ`.
    fn gradient(&self, g: [f64; 2]) -> [f64; 2] {
        let [[r00, r01], [_, r11]] = self.r;
        let a = g[0] / r00;
        [a, (g[1] - r01 * a) / r11]
    }
}

/// The argmin problem: per-entry negative profiled log-likelihood, in the
/// coordinates `z` of [`Metric`].
struct Objective<'a> {
    data: &'a Centered,
    family: KernelFamily,
    step: f64,
    jitter: JitterPolicy,
    method: LikelihoodMethod,
    scale: f64,
    origin: [f64; 2],
    metric: Metric,
    /// Cost and gradient are asked for separately at the same point.
    cache: Mutex<Option<([f64; 2], ProfiledLikelihood)>>,
    evaluations: Mutex<usize>,
}

impl Objective<'_> {
    /// `θ = θ₀ + R⁻¹ z`.
    fn theta(&self, z: &[f64; 2]) -> [f64; 2] {
        let d = self.metric.step(*z);
        [self.origin[0] + d[0], self.origin[1] + d[1]]
    }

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
        let value = profiled_log_likelihood_with(
            self.data,
            self.family,
            self.step,
            Hyperparameters::from_log(*theta),
            &self.jitter,
            self.method,
        )?;
        if let Ok(mut n) = self.evaluations.lock() {
            *n += 1;
        }
        if let Ok(mut cache) = self.cache.lock() {
            *cache = Some((*theta, value.clone()));
        }
        Ok(value)
    }

    fn coordinates(p: &[f64]) -> std::result::Result<[f64; 2], argmin::core::Error> {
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
        let v = self.evaluate(&self.theta(&Objective::coordinates(p)?))?;
        Ok(-v.log_likelihood * self.scale)
    }
}

impl Gradient for &Objective<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, p: &Self::Param) -> std::result::Result<Vec<f64>, argmin::core::Error> {
        let v = self.evaluate(&self.theta(&Objective::coordinates(p)?))?;
        let g = [-v.gradient[0] * self.scale, -v.gradient[1] * self.scale];
        Ok(self.metric.gradient(g).to_vec())
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::model::MvgpParameters;

    fn sampled(family: KernelFamily, h: Hyperparameters, t: usize) -> Centered {
        let sigma = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 0.3 });
        let truth =
            Mvgp::new(MvgpParameters { family, hyperparameters: h, step: 1.0, mean: Mat::zeros(t, 2), sigma }).unwrap();
        let dist = truth.distribution().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let reps: Vec<Mat<f64>> = (0..8).map(|_| dist.sample(&mut rng)).collect();
        Centered::empirical(&reps).unwrap()
    }

    #[test]
    fn the_metric_maps_steps_and_gradients_dually() {
        let m =
            Metric::at(KernelFamily::Matern32, 1.0, Hyperparameters { length_scale: 7.0, noise_variance: 0.1 }, 300);
        assert_ne!(m, Metric::IDENTITY);
        // ⟨R⁻ᵀ g, z⟩ = ⟨g, R⁻¹ z⟩ for any g, z.
        let (g, z) = ([0.3, -1.2], [2.0, 0.7]);
        let (gz, sz) = (m.gradient(g), m.step(z));
        let lhs = gz[0] * z[0] + gz[1] * z[1];
        let rhs = g[0] * sz[0] + g[1] * sz[1];
        assert!((lhs - rhs).abs() < 1e-12, "{lhs} vs {rhs}");
    }

    #[test]
    fn the_whittle_information_approximates_the_observed_one() {
        // At the optimum the per-entry Hessian of the objective in z is near
        // the identity; checked by central differences of the gradient.
        for family in [KernelFamily::SquaredExponential, KernelFamily::Matern52] {
            let h = Hyperparameters { length_scale: 10.0, noise_variance: 0.05 };
            let data = sampled(family, h, 400);
            let model = MvgpSettings { family, ..Default::default() }.check().unwrap().fit_centered(&data).unwrap();
            let at = model.hyperparameters();
            let objective = Objective {
                data: &data,
                family,
                step: 1.0,
                jitter: JitterPolicy::default(),
                method: LikelihoodMethod::Auto,
                scale: 1.0 / (data.replications() * data.frames() * data.joints()) as f64,
                origin: at.to_log(),
                metric: Metric::at(family, 1.0, at, data.frames()),
                cache: Mutex::new(None),
                evaluations: Mutex::new(0),
            };
            let grad = |z: [f64; 2]| (&objective).gradient(&z.to_vec()).unwrap();
            let eps = 1e-4;
            for (p, unit) in [[1.0, 0.0], [0.0, 1.0]].into_iter().enumerate() {
                let up = grad([eps * unit[0], eps * unit[1]]);
                let down = grad([-eps * unit[0], -eps * unit[1]]);
                let column: Vec<f64> = up.iter().zip(&down).map(|(u, d)| (u - d) / (2.0 * eps)).collect();
                assert!((column[p] - 1.0).abs() < 0.1, "{family:?}: Hessian[{p}][{p}] = {} in z", column[p]);
                assert!(column[1 - p].abs() < 0.1, "{family:?}: Hessian[{p}][{}] = {} in z", 1 - p, column[1 - p]);
            }
        }
    }

    #[test]
    fn far_starts_reach_the_same_optimum() {
        let family = KernelFamily::SquaredExponential;
        let data = sampled(family, Hyperparameters { length_scale: 10.0, noise_variance: 0.05 }, 300);
        let fit = |initial| {
            let model = MvgpSettings { initial, ..Default::default() }.check().unwrap().fit_centered(&data).unwrap();
            model.hyperparameters().to_log()
        };
        let best = fit(None);
        for far in [(2.0, 1.0), (80.0, 1e-3), (10.0, 3.0)] {
            let got = fit(Some(Hyperparameters { length_scale: far.0, noise_variance: far.1 }));
            assert!(
                (got[0] - best[0]).abs() < 1e-4 && (got[1] - best[1]).abs() < 1e-4,
                "from {far:?}: {got:?} vs {best:?}"
            );
        }
    }

    #[test]
    fn the_moment_start_is_near_the_truth() {
        for family in [KernelFamily::SquaredExponential, KernelFamily::Matern32, KernelFamily::Matern52] {
            let h = Hyperparameters { length_scale: 12.0, noise_variance: 0.05 };
            let start = initial_guess(&sampled(family, h, 600), family, 1.0);
            assert!((start.length_scale / 12.0 - 1.0).abs() < 0.15, "{family:?}: {start:?}");
            assert!((start.noise_variance / 0.05 - 1.0).abs() < 0.5, "{family:?}: {start:?}");
        }
    }
}
