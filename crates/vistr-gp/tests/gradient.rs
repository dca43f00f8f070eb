//! The analytic gradient of the profiled log-likelihood against central
//! finite differences in `(log ℓ, log σ²)`, for every kernel family.

mod common;

use vistr_gp::{Centered, Hyperparameters, KernelFamily, profiled_log_likelihood};

#[test]
fn gradient_matches_finite_differences() {
    let truth_h = Hyperparameters { length_scale: 6.0, noise_variance: 0.1 };
    for family in [KernelFamily::SquaredExponential, KernelFamily::Matern32, KernelFamily::Matern52] {
        let model = common::truth(family, truth_h, 80, 3);
        let reps = common::sample(&model, 5, 11);
        let data = Centered::empirical(&reps).unwrap();
        // Away from the optimum, so the gradient is not near zero.
        for at in [
            Hyperparameters { length_scale: 3.0, noise_variance: 0.3 },
            Hyperparameters { length_scale: 9.0, noise_variance: 0.02 },
        ] {
            let eval = |log: [f64; 2]| {
                profiled_log_likelihood(&data, family, 1.0, Hyperparameters::from_log(log), &Default::default())
                    .unwrap()
            };
            let base = at.to_log();
            let g = eval(base).gradient;
            let h = 1e-5;
            for p in 0..2 {
                let mut up = base;
                let mut down = base;
                up[p] += h;
                down[p] -= h;
                let fd = (eval(up).log_likelihood - eval(down).log_likelihood) / (2.0 * h);
                let err = (fd - g[p]).abs() / g[p].abs().max(1.0);
                assert!(err < 1e-6, "{family:?} at {at:?}, parameter {p}: analytic {} vs fd {fd}", g[p]);
            }
        }
    }
}
