//! The MVGP log-likelihood with `Σ` profiled out, and its analytic gradient.
//!
//! For `N` i.i.d. replications `R_i ~ MN(M, K', Σ)` on a grid of `T` frames
//! with `J` joints, write `D_i = R_i − M` and `S = Σ_i D_iᵀ K'⁻¹ D_i`. The
//! log-likelihood is
//!
//! `L = −NTJ/2 log 2π − NT/2 log|Σ| − NJ/2 log|K'| − ½ tr(Σ⁻¹ S)`,
//!
//! maximised over `Σ` in closed form by `Σ̂ = S / (NT)`, which leaves
//!
//! `L(θ) = −NTJ/2 (log 2π + 1) − NT/2 log|Σ̂(θ)| − NJ/2 log|K'(θ)|`.
//!
//! With `A_i = K'⁻¹ D_i` its derivative along any parameter `p` of `K'` is
//!
//! `∂L/∂p = −½ tr( (NJ K'⁻¹ − Σ_i A_i Σ̂⁻¹ A_iᵀ) ∂K'/∂p )`.
//!
//! On the regular grid `K'` is symmetric Toeplitz. By default
//! ([`LikelihoodMethod::Auto`]) `log|K'|`, `A_i` and the diagonal sums of
//! `K'⁻¹` come from the Levinson–Durbin recursion in `O(T² NJ)`, with the
//! dense jittered Cholesky as the reference and the fallback when the
//! recursion is not trusted.
//!
//! # Scale convention
//! `(K', Σ)` and `(c K', Σ / c)` give the same distribution, so one scale must
//! be fixed. Here **the kernel's signal variance is one**: `K' = K_corr(ℓ) +
//! σ² I` with `K_corr(0) = 1`, the free kernel parameters are `θ = (log ℓ,
//! log σ²)` and `Σ` carries the amplitude. A fit with a free signal variance
//! `σ_s²` corresponds to `(1, σ²/σ_s², σ_s² Σ)` here.

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatRef, Par};

use crate::cholesky::{JitterPolicy, JitteredCholesky};
use crate::data::Centered;
use crate::error::{GpError, Result};
use crate::kernel::{Kernel, KernelFamily, NoisyKernel};
use crate::toeplitz::{Durbin, Unstable, lower_diagonal_sums, toeplitz, trace_with_toeplitz};

/// The free kernel parameters under the scale convention (signal variance 1).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Hyperparameters {
    /// Length scale `ℓ`, in the grid's units.
    pub length_scale: f64,
    /// Noise variance `σ²`, relative to the unit signal variance.
    pub noise_variance: f64,
}

impl Hyperparameters {
    /// `(log ℓ, log σ²)`, the optimiser's coordinates.
    pub fn to_log(self) -> [f64; 2] {
        [self.length_scale.ln(), self.noise_variance.ln()]
    }

    /// Inverse of [`Hyperparameters::to_log`].
    pub fn from_log(log: [f64; 2]) -> Self {
        Self { length_scale: log[0].exp(), noise_variance: log[1].exp() }
    }

    /// The noisy kernel `k' = k_corr + σ² δ` of family `family`.
    ///
    /// # Panics
    /// If a parameter is not finite and positive.
    #[track_caller]
    pub fn kernel(self, family: KernelFamily) -> NoisyKernel {
        NoisyKernel::new(Kernel::new(family, self.length_scale, 1.0), self.noise_variance)
    }
}

/// How `K'` is factorised in [`profiled_log_likelihood_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum LikelihoodMethod {
    /// Levinson–Durbin, falling back to [`LikelihoodMethod::Dense`] when the
    /// recursion is not trusted (a reflection coefficient within `1e-6` of
    /// ±1 in `1 − κ²`, or a backward error of the last prediction filter
    /// above `1e-13`): `O(T² NJ)` per evaluation instead of `O(T³)`.
    #[default]
    Auto,
    /// The jittered dense Cholesky and explicit inverse of `K'`: the
    /// reference, `O(T³)`.
    Dense,
    /// Levinson–Durbin only; an untrusted recursion is an error.
    Levinson,
}

/// The profiled log-likelihood at one point.
#[derive(Debug, Clone)]
pub struct ProfiledLikelihood {
    /// `L(θ)`, the log-likelihood at `Σ = Σ̂(θ)`.
    pub log_likelihood: f64,
    /// `Σ̂(θ) = S / (NT)`, the maximum-likelihood `Σ` (`J × J`).
    pub sigma: Mat<f64>,
    /// `(∂L/∂log ℓ, ∂L/∂log σ²)`.
    pub gradient: [f64; 2],
    /// Jitter the Cholesky of `K'` had to add (zero if none, and always zero
    /// on the Levinson path).
    pub jitter: f64,
    /// The path that was taken: [`LikelihoodMethod::Dense`] or
    /// [`LikelihoodMethod::Levinson`], never `Auto`.
    pub method: LikelihoodMethod,
}

/// Evaluates the profiled log-likelihood and its gradient
/// ([`LikelihoodMethod::Auto`]).
///
/// `step` is the grid spacing (frames are `step` apart).
///
/// # Errors
/// [`GpError::NotPositiveDefinite`] if `K'` cannot be factorised within the
/// jitter policy or `Σ̂` is singular (e.g. a joint whose residuals are all
/// equal to the mean), [`GpError::NonFinite`] for non-finite parameters.
pub fn profiled_log_likelihood(
    data: &Centered,
    family: KernelFamily,
    step: f64,
    params: Hyperparameters,
    jitter: &JitterPolicy,
) -> Result<ProfiledLikelihood> {
    profiled_log_likelihood_with(data, family, step, params, jitter, LikelihoodMethod::Auto)
}

/// `K'⁻¹` as the likelihood needs it: `log|K'|`, `A = K'⁻¹ D` and the
/// diagonal sums of `K'⁻¹`.
struct Solved {
    log_det: f64,
    a: Mat<f64>,
    inverse_sums: Vec<f64>,
    jitter: f64,
    method: LikelihoodMethod,
}

fn solve_dense(col: &[f64], d: MatRef<'_, f64>, jitter: &JitterPolicy, par: Par) -> Result<Solved> {
    let chol = JitteredCholesky::factor(toeplitz(col).as_ref(), "K'", jitter)?;
    let inverse = chol.inverse();
    let mut a = Mat::<f64>::zeros(d.nrows(), d.ncols());
    matmul(a.as_mut(), Accum::Replace, inverse.as_ref(), d, 1.0, par);
    Ok(Solved {
        log_det: chol.log_det(),
        a,
        inverse_sums: lower_diagonal_sums(inverse.as_ref()),
        jitter: chol.jitter(),
        method: LikelihoodMethod::Dense,
    })
}

fn solve_levinson(col: &[f64], d: MatRef<'_, f64>, par: Par) -> std::result::Result<Solved, Unstable> {
    let durbin = Durbin::factor(col)?;
    let a = durbin.unwhiten(durbin.whiten(d, par).as_ref(), par);
    Ok(Solved {
        log_det: durbin.log_det(),
        a,
        inverse_sums: durbin.inverse_diagonal_sums(),
        jitter: 0.0,
        method: LikelihoodMethod::Levinson,
    })
}

/// [`profiled_log_likelihood`] with a chosen factorisation of `K'`.
///
/// # Errors
/// As [`profiled_log_likelihood`]; with [`LikelihoodMethod::Levinson`] also
/// [`GpError::NotPositiveDefinite`] when the recursion is not trusted.
pub fn profiled_log_likelihood_with(
    data: &Centered,
    family: KernelFamily,
    step: f64,
    params: Hyperparameters,
    jitter: &JitterPolicy,
    method: LikelihoodMethod,
) -> Result<ProfiledLikelihood> {
    for (what, v) in [("length scale", params.length_scale), ("noise variance", params.noise_variance)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(GpError::NonFinite { what, value: v });
        }
    }
    let t = data.frames();
    let j = data.joints;
    let n = data.replications;
    let par = if t >= PARALLEL_FRAMES { faer::get_global_parallelism() } else { Par::Seq };
    let kernel = Kernel::new(family, params.length_scale, 1.0);

    // K' and ∂K'/∂log ℓ are symmetric Toeplitz on a regular grid. Kernel
    // values below 1e-30 (far below the rounding of K') are set to zero:
    // left in, the squared exponential's tail makes the factorisations run
    // on subnormal numbers, several times slower.
    let mut col: Vec<f64> = (0..t)
        .map(|k| kernel.at_distance(k as f64 * step))
        .map(|v| if v.abs() < NEGLIGIBLE_CORRELATION { 0.0 } else { v })
        .collect();
    col[0] += params.noise_variance;
    let dcol: Vec<f64> = (0..t).map(|k| kernel.d_log_length_scale(k as f64 * step)).collect();
    let d = data.stacked.as_ref();
    let solved = match method {
        LikelihoodMethod::Dense => solve_dense(&col, d, jitter, par)?,
        LikelihoodMethod::Levinson => solve_levinson(&col, d, par).map_err(|why| GpError::NotPositiveDefinite {
            what: "K' (Levinson-Durbin)",
            dim: t,
            pivot: match why {
                Unstable::Reflection { order } => order,
                Unstable::Residual(_) => t,
            },
            jitter: 0.0,
        })?,
        LikelihoodMethod::Auto => match solve_levinson(&col, d, par) {
            Ok(solved) => solved,
            Err(_) => solve_dense(&col, d, jitter, par)?,
        },
    };
    let a = solved.a;

    // S = Σ_i D_iᵀ A_i.
    let mut s = Mat::<f64>::zeros(j, j);
    for i in 0..n {
        matmul(s.as_mut(), Accum::Add, d.subcols(i * j, j).transpose(), a.subcols(i * j, j), 1.0, Par::Seq);
    }
    let nt = (n * t) as f64;
    let sigma = Mat::from_fn(j, j, |r, c| 0.5 * (s[(r, c)] + s[(c, r)]) / nt);
    let sigma_chol = JitteredCholesky::factor(sigma.as_ref(), "Sigma-hat", &NO_JITTER)?;
    let log_det_sigma = sigma_chol.log_det();
    let (nf, tf, jf) = (n as f64, t as f64, j as f64);
    let log_likelihood = -0.5 * nf * tf * jf * ((2.0 * std::f64::consts::PI).ln() + 1.0)
        - 0.5 * nf * tf * log_det_sigma
        - 0.5 * nf * jf * solved.log_det;

    // B_iᵀ = L_Σ⁻¹ A_iᵀ, so Σ_i A_i Σ̂⁻¹ A_iᵀ = B Bᵀ, and with
    // X = NJ K'⁻¹ − B Bᵀ the gradient is −½ tr(X ∂K'/∂p). Only the diagonal
    // sums of X are needed, so only the lower triangle of B Bᵀ is formed.
    let mut bt = a.transpose().to_owned();
    for i in 0..n {
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            sigma_chol.l(),
            bt.subrows_mut(i * j, j),
            Par::Seq,
        );
    }
    let mut bbt = Mat::<f64>::zeros(t, t);
    triangular::matmul(
        bbt.as_mut(),
        BlockStructure::TriangularLower,
        Accum::Replace,
        bt.transpose(),
        BlockStructure::Rectangular,
        bt.as_ref(),
        BlockStructure::Rectangular,
        1.0,
        par,
    );
    let x_sums: Vec<f64> = solved
        .inverse_sums
        .iter()
        .zip(lower_diagonal_sums(bbt.as_ref()))
        .map(|(k_inv, b)| nf * jf * k_inv - b)
        .collect();
    let g_len = trace_with_toeplitz(&x_sums, &dcol);
    let g_noise = params.noise_variance * x_sums[0];
    Ok(ProfiledLikelihood {
        log_likelihood,
        sigma,
        gradient: [-0.5 * g_len, -0.5 * g_noise],
        jitter: solved.jitter,
        method: solved.method,
    })
}

/// Correlations below this are dropped from `K'` (signal variance one).
const NEGLIGIBLE_CORRELATION: f64 = 1e-30;

/// From this many frames the likelihood's `T x T` products run on faer's threads. Below,
/// waking the threads costs about what they save, and it makes the time swing from run to
/// run: on 2 cores, 0.64-1.26 ms at T = 300 against a steady 0.77 ms on one thread, and
/// 2.4-3.8 ms against 2.9 ms at T = 634; at T = 1500, 15-18 ms against 19-20 ms.
const PARALLEL_FRAMES: usize = 1000;

/// A covariance estimate must be positive definite as it stands.
pub(crate) const NO_JITTER: JitterPolicy = JitterPolicy { initial_relative: 1e-12, growth: 10.0, max_attempts: 0 };
