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
//! # Scale convention
//! `(K', Σ)` and `(c K', Σ / c)` give the same distribution, so one scale must
//! be fixed. Here **the kernel's signal variance is one**: `K' = K_corr(ℓ) +
//! σ² I` with `K_corr(0) = 1`, the free kernel parameters are `θ = (log ℓ,
//! log σ²)` and `Σ` carries the amplitude. A fit with a free signal variance
//! `σ_s²` corresponds to `(1, σ²/σ_s², σ_s² Σ)` here.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat};

use crate::cholesky::{JitterPolicy, JitteredCholesky};
use crate::data::Centered;
use crate::error::{GpError, Result};
use crate::kernel::{Kernel, KernelFamily, NoisyKernel, toeplitz};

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

/// The profiled log-likelihood at one point.
#[derive(Debug, Clone)]
pub struct ProfiledLikelihood {
    /// `L(θ)`, the log-likelihood at `Σ = Σ̂(θ)`.
    pub log_likelihood: f64,
    /// `Σ̂(θ) = S / (NT)`, the maximum-likelihood `Σ` (`J × J`).
    pub sigma: Mat<f64>,
    /// `(∂L/∂log ℓ, ∂L/∂log σ²)`.
    pub gradient: [f64; 2],
    /// Jitter the Cholesky of `K'` had to add (zero if none).
    pub jitter: f64,
}

/// Evaluates the profiled log-likelihood and its gradient.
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
    for (what, v) in [("length scale", params.length_scale), ("noise variance", params.noise_variance)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(GpError::NonFinite { what, value: v });
        }
    }
    let t = data.frames();
    let j = data.joints;
    let n = data.replications;
    let par = faer::get_global_parallelism();
    let kernel = Kernel::new(family, params.length_scale, 1.0);

    // K' and ∂K'/∂log ℓ are symmetric Toeplitz on a regular grid.
    let col: Vec<f64> = (0..t).map(|k| kernel.at_distance(k as f64 * step)).collect();
    let dcol: Vec<f64> = (0..t).map(|k| kernel.d_log_length_scale(k as f64 * step)).collect();
    let mut kp = toeplitz(&col);
    for i in 0..t {
        kp[(i, i)] += params.noise_variance;
    }
    let chol = JitteredCholesky::factor(kp.as_ref(), "K'", jitter)?;
    let log_det_k = chol.log_det();
    let mut x = chol.inverse();

    // A = K'⁻¹ D (T × NJ) and S = Σ_i D_iᵀ A_i.
    let mut a = Mat::<f64>::zeros(t, n * j);
    matmul(a.as_mut(), Accum::Replace, x.as_ref(), data.stacked.as_ref(), 1.0, par);
    let mut s = Mat::<f64>::zeros(j, j);
    for i in 0..n {
        matmul(
            s.as_mut(),
            Accum::Add,
            data.stacked.subcols(i * j, j).transpose(),
            a.subcols(i * j, j),
            1.0,
            faer::Par::Seq,
        );
    }
    let nt = (n * t) as f64;
    let sigma = Mat::from_fn(j, j, |r, c| 0.5 * (s[(r, c)] + s[(c, r)]) / nt);
    let sigma_chol = JitteredCholesky::factor(sigma.as_ref(), "Sigma-hat", &NO_JITTER)?;
    let log_det_sigma = sigma_chol.log_det();
    let (nf, tf, jf) = (n as f64, t as f64, j as f64);
    let log_likelihood = -0.5 * nf * tf * jf * ((2.0 * std::f64::consts::PI).ln() + 1.0)
        - 0.5 * nf * tf * log_det_sigma
        - 0.5 * nf * jf * log_det_k;

    // B_iᵀ = L_Σ⁻¹ A_iᵀ, so Σ_i A_i Σ̂⁻¹ A_iᵀ = B Bᵀ; X = NJ K'⁻¹ − B Bᵀ.
    let mut bt = a.transpose().to_owned();
    for i in 0..n {
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            sigma_chol.l(),
            bt.subrows_mut(i * j, j),
            faer::Par::Seq,
        );
    }
    x *= faer::Scale(nf * jf);
    matmul(x.as_mut(), Accum::Add, bt.transpose(), bt.as_ref(), -1.0, par);
    // tr(X T(c)) for a symmetric Toeplitz T(c) is Σ_k c_k s_k(X), s_k the sum
    // of both k-th diagonals (the main diagonal once).
    let mut g_len = 0.0;
    let mut trace = 0.0;
    for c in 0..t {
        let colx = x.col(c);
        trace += colx[c];
        g_len += dcol[0] * colx[c];
        for r in (c + 1)..t {
            g_len += 2.0 * dcol[r - c] * colx[r];
        }
    }
    let g_noise = params.noise_variance * trace;
    Ok(ProfiledLikelihood { log_likelihood, sigma, gradient: [-0.5 * g_len, -0.5 * g_noise], jitter: chol.jitter() })
}

/// A covariance estimate must be positive definite as it stands.
pub(crate) const NO_JITTER: JitterPolicy = JitterPolicy { initial_relative: 1e-12, growth: 10.0, max_attempts: 0 };
