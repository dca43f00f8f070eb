//! Shared helpers for the integration tests.
#![allow(dead_code)]

use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vistr_gp::{Hyperparameters, KernelFamily, Mvgp, MvgpParameters};

/// A fixed, well-conditioned but clearly non-diagonal `J × J` covariance.
pub fn sigma(j: usize) -> Mat<f64> {
    let b = Mat::from_fn(j, j, |r, c| if r == c { 1.0 } else { 0.3 * (((r * 5 + c * 3) % 7) as f64 / 7.0 - 0.4) });
    let mut s = &b * b.transpose();
    for i in 0..j {
        s[(i, i)] += 0.1 * (i + 1) as f64;
    }
    s
}

/// A known MVGP with a non-zero, time-varying mean.
pub fn truth(family: KernelFamily, hyper: Hyperparameters, t: usize, j: usize) -> Mvgp {
    let mean = Mat::from_fn(t, j, |r, c| ((r as f64) / 40.0 + c as f64).sin());
    Mvgp::new(MvgpParameters { family, hyperparameters: hyper, step: 1.0, mean, sigma: sigma(j) }).expect("valid truth")
}

/// `n` replications sampled from `model`.
pub fn sample(model: &Mvgp, n: usize, seed: u64) -> Vec<Mat<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dist = model.distribution().expect("distribution");
    (0..n).map(|_| dist.sample(&mut rng)).collect()
}

/// Relative Frobenius distance `‖a − b‖ / ‖b‖`.
pub fn rel_frobenius(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    (a - b).norm_l2() / b.norm_l2()
}
