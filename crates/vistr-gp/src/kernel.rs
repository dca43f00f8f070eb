//! Stationary covariance kernels over a 1-D input (time), and the noise term.
//!
//! Every kernel here is a function of the distance `τ = |x − x'|` only:
//!
//! | family | `k(τ)` |
//! | --- | --- |
//! | squared exponential | `σ_s² exp(−τ² / (2ℓ²))` |
//! | Matérn 3/2 | `σ_s² (1 + a) e^{−a}`, `a = √3 τ / ℓ` |
//! | Matérn 5/2 | `σ_s² (1 + a + a²/3) e^{−a}`, `a = √5 τ / ℓ` |
//!
//! [`NoisyKernel`] adds the white-noise term `σ² δ(x, x')` of the paper's
//! `k' = k + σ² δ`.

use faer::Mat;

/// Which stationary kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum KernelFamily {
    /// Squared exponential (the paper's kernel).
    SquaredExponential,
    /// Matérn with smoothness 3/2 (once differentiable paths).
    Matern32,
    /// Matérn with smoothness 5/2 (twice differentiable paths).
    Matern52,
}

/// A stationary kernel: family, length scale `ℓ` and signal variance `σ_s²`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Kernel {
    /// The family.
    pub family: KernelFamily,
    /// Length scale `ℓ`, in the units of the input (e.g. frames or seconds).
    pub length_scale: f64,
    /// Signal variance `σ_s²` (the kernel's value at distance zero).
    pub variance: f64,
}

impl Kernel {
    /// A kernel of `family` with the given length scale and signal variance.
    ///
    /// # Panics
    /// If either value is not finite and positive.
    #[track_caller]
    pub fn new(family: KernelFamily, length_scale: f64, variance: f64) -> Self {
        assert!(
            length_scale.is_finite() && length_scale > 0.0,
            "length scale must be finite and positive, got {length_scale}"
        );
        assert!(variance.is_finite() && variance > 0.0, "signal variance must be finite and positive, got {variance}");
        Self { family, length_scale, variance }
    }

    /// The paper's squared-exponential kernel.
    ///
    /// # Panics
    /// As [`Kernel::new`].
    #[track_caller]
    pub fn squared_exponential(length_scale: f64, variance: f64) -> Self {
        Self::new(KernelFamily::SquaredExponential, length_scale, variance)
    }

    /// `k(x, x')`.
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        self.at_distance((x - y).abs())
    }

    /// `k` as a function of the distance `τ ≥ 0`.
    pub fn at_distance(&self, tau: f64) -> f64 {
        self.variance * self.correlation(tau)
    }

    /// The correlation `k(τ) / σ_s²`.
    pub fn correlation(&self, tau: f64) -> f64 {
        let l = self.length_scale;
        match self.family {
            KernelFamily::SquaredExponential => (-0.5 * (tau / l).powi(2)).exp(),
            KernelFamily::Matern32 => {
                let a = 3f64.sqrt() * tau / l;
                (1.0 + a) * (-a).exp()
            }
            KernelFamily::Matern52 => {
                let a = 5f64.sqrt() * tau / l;
                (1.0 + a + a * a / 3.0) * (-a).exp()
            }
        }
    }

    /// `∂k(τ) / ∂ log ℓ`, the derivative with respect to the log length scale.
    pub fn d_log_length_scale(&self, tau: f64) -> f64 {
        let l = self.length_scale;
        let c = match self.family {
            KernelFamily::SquaredExponential => {
                let u = (tau / l).powi(2);
                u * (-0.5 * u).exp()
            }
            KernelFamily::Matern32 => {
                let a = 3f64.sqrt() * tau / l;
                a * a * (-a).exp()
            }
            KernelFamily::Matern52 => {
                let a = 5f64.sqrt() * tau / l;
                a * a * (1.0 + a) / 3.0 * (-a).exp()
            }
        };
        self.variance * c
    }

    /// The cross-covariance matrix `[k(x_i, y_j)]`.
    pub fn matrix(&self, xs: &[f64], ys: &[f64]) -> Mat<f64> {
        Mat::from_fn(xs.len(), ys.len(), |i, j| self.eval(xs[i], ys[j]))
    }
}

/// A kernel plus a white-noise term: `k'(x, x') = k(x, x') + σ² δ(x, x')`.
///
/// The noise enters only where the two inputs are the same observation, i.e.
/// on the diagonal of a Gram matrix, never in a cross-covariance between
/// distinct observations.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NoisyKernel {
    /// The noise-free part `k`.
    pub kernel: Kernel,
    /// The noise variance `σ²` (may be zero).
    pub noise_variance: f64,
}

impl NoisyKernel {
    /// `k + σ² δ`.
    ///
    /// # Panics
    /// If `noise_variance` is negative or not finite.
    #[track_caller]
    pub fn new(kernel: Kernel, noise_variance: f64) -> Self {
        assert!(
            noise_variance.is_finite() && noise_variance >= 0.0,
            "noise variance must be finite and non-negative, got {noise_variance}"
        );
        Self { kernel, noise_variance }
    }

    /// The variance of one noisy observation, `k(0) + σ²`.
    pub fn observation_variance(&self) -> f64 {
        self.kernel.variance + self.noise_variance
    }

    /// The Gram matrix `K' = [k(x_i, x_j)] + σ² I` of one set of inputs.
    pub fn gram(&self, xs: &[f64]) -> Mat<f64> {
        let mut k = self.kernel.matrix(xs, xs);
        for i in 0..xs.len() {
            k[(i, i)] += self.noise_variance;
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kernels() -> [Kernel; 3] {
        [
            Kernel::new(KernelFamily::SquaredExponential, 2.5, 1.7),
            Kernel::new(KernelFamily::Matern32, 2.5, 1.7),
            Kernel::new(KernelFamily::Matern52, 2.5, 1.7),
        ]
    }

    #[test]
    fn value_at_zero_is_the_variance() {
        for k in kernels() {
            assert!((k.eval(3.0, 3.0) - 1.7).abs() < 1e-15);
        }
    }

    #[test]
    fn known_values() {
        // Closed forms evaluated by hand at τ = ℓ.
        let [se, m32, m52] = kernels();
        let s3 = 3f64.sqrt();
        let s5 = 5f64.sqrt();
        assert!((se.at_distance(2.5) - 1.7 * (-0.5f64).exp()).abs() < 1e-14);
        assert!((m32.at_distance(2.5) - 1.7 * (1.0 + s3) * (-s3).exp()).abs() < 1e-14);
        assert!((m52.at_distance(2.5) - 1.7 * (1.0 + s5 + 5.0 / 3.0) * (-s5).exp()).abs() < 1e-14);
    }

    #[test]
    fn length_scale_derivative_matches_finite_differences() {
        for k in kernels() {
            for tau in [0.0, 0.3, 1.0, 2.5, 7.0] {
                let h: f64 = 1e-6;
                let up = Kernel { length_scale: k.length_scale * h.exp(), ..k };
                let down = Kernel { length_scale: k.length_scale * (-h).exp(), ..k };
                let fd = (up.at_distance(tau) - down.at_distance(tau)) / (2.0 * h);
                let an = k.d_log_length_scale(tau);
                assert!((fd - an).abs() < 1e-8, "{k:?} τ={tau}: fd {fd} vs {an}");
            }
        }
    }

    #[test]
    fn noise_only_on_the_diagonal() {
        let nk = NoisyKernel::new(kernels()[0], 0.25);
        let g = nk.gram(&[0.0, 1.0, 2.0]);
        assert!((g[(0, 0)] - 1.95).abs() < 1e-15);
        assert!((g[(0, 1)] - kernels()[0].at_distance(1.0)).abs() < 1e-15);
    }

    #[test]
    #[should_panic(expected = "length scale must be finite and positive")]
    fn rejects_a_negative_length_scale() {
        let _ = Kernel::squared_exponential(-1.0, 1.0);
    }
}
