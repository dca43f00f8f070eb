//! The Levinson–Durbin likelihood path against the dense Cholesky reference,
//! and the fallback from one to the other.
//!
//! Both paths are accurate to about `κ(K') ε`, so the agreement asked for is
//! `1e-9` relative where that is smaller, and `10 κ̂ ε` beyond, with the
//! bound `κ̂ = ‖K'‖_∞ / σ² ≥ κ(K')` (the kernel part is positive
//! semi-definite, so `λ_min ≥ σ²`).

mod common;

use vistr_gp::{
    Centered, Hyperparameters, KernelFamily, LikelihoodMethod, MvgpSettings, ProfiledLikelihood,
    profiled_log_likelihood, profiled_log_likelihood_with,
};

const FAMILIES: [KernelFamily; 3] = [KernelFamily::SquaredExponential, KernelFamily::Matern32, KernelFamily::Matern52];

fn data(t: usize) -> Centered {
    let truth = common::truth(
        KernelFamily::SquaredExponential,
        Hyperparameters { length_scale: 8.0, noise_variance: 0.05 },
        t,
        3,
    );
    Centered::empirical(&common::sample(&truth, 6, 21)).unwrap()
}

fn eval(data: &Centered, family: KernelFamily, h: Hyperparameters, method: LikelihoodMethod) -> ProfiledLikelihood {
    profiled_log_likelihood_with(data, family, 1.0, h, &Default::default(), method).unwrap()
}

/// `κ̂ = ‖K'‖_∞ / σ²` on a grid of `t` frames.
fn condition_bound(family: KernelFamily, h: Hyperparameters, t: usize) -> f64 {
    let k = h.kernel(family);
    let row: f64 = (1..t).map(|d| k.kernel.at_distance(d as f64).abs()).sum::<f64>() * 2.0 + 1.0 + h.noise_variance;
    row / h.noise_variance
}

#[track_caller]
fn agree(fast: &ProfiledLikelihood, dense: &ProfiledLikelihood, tol: f64, what: &str) {
    let rel = |a: f64, b: f64, scale: f64| (a - b).abs() / scale;
    let ll = rel(fast.log_likelihood, dense.log_likelihood, dense.log_likelihood.abs().max(1.0));
    assert!(ll <= tol, "{what}: log-likelihood {} vs {} ({ll:e} > {tol:e})", fast.log_likelihood, dense.log_likelihood);
    let sigma = (&fast.sigma - &dense.sigma).norm_max() / dense.sigma.norm_max();
    assert!(sigma <= tol, "{what}: Sigma-hat off by {sigma:e} > {tol:e}");
    // The gradient relative to its own size, or to one near a stationary point.
    let g_scale = dense.gradient[0].abs().max(dense.gradient[1].abs()).max(1.0);
    for p in 0..2 {
        let g = rel(fast.gradient[p], dense.gradient[p], g_scale);
        assert!(g <= tol, "{what}: gradient {p} {} vs {} ({g:e} > {tol:e})", fast.gradient[p], dense.gradient[p]);
    }
}

#[test]
fn levinson_agrees_with_the_dense_path_over_length_scales_and_noise() {
    let t = 160;
    let data = data(t);
    for family in FAMILIES {
        for length_scale in [0.4, 2.0, 8.0, 25.0, 60.0] {
            // Down to σ² = 1e-6, where κ(K') reaches ~1e8 for the smooth kernels.
            for noise_variance in [1.0, 0.05, 1e-3, 1e-4, 1e-6] {
                let h = Hyperparameters { length_scale, noise_variance };
                let dense = eval(&data, family, h, LikelihoodMethod::Dense);
                let fast = eval(&data, family, h, LikelihoodMethod::Levinson);
                assert_eq!((dense.method, fast.method), (LikelihoodMethod::Dense, LikelihoodMethod::Levinson));
                let tol = (10.0 * condition_bound(family, h, t) * f64::EPSILON).max(1e-9);
                agree(&fast, &dense, tol, &format!("{family:?} at {h:?}"));
                // Auto takes the fast path wherever it is trusted.
                let auto = eval(&data, family, h, LikelihoodMethod::Auto);
                assert_eq!(auto.method, LikelihoodMethod::Levinson, "{family:?} at {h:?}");
            }
        }
    }
}

#[test]
fn well_conditioned_points_agree_to_1e9_at_the_paper_length() {
    let t = 634;
    let data = data(t);
    for family in FAMILIES {
        for (length_scale, noise_variance) in [(15.0, 0.05), (5.0, 0.2), (40.0, 0.01)] {
            let h = Hyperparameters { length_scale, noise_variance };
            let dense = eval(&data, family, h, LikelihoodMethod::Dense);
            let fast = eval(&data, family, h, LikelihoodMethod::Auto);
            assert_eq!(fast.method, LikelihoodMethod::Levinson);
            agree(&fast, &dense, 1e-9, &format!("{family:?} at {h:?}"));
        }
    }
}

#[test]
fn a_numerically_singular_k_falls_back_to_the_jittered_cholesky() {
    let t = 60;
    let data = data(t);
    // ℓ = 3000 frames with almost no noise: 1 − κ₁² ≈ 1e-7, so Durbin refuses
    // and the dense path needs jitter.
    let h = Hyperparameters { length_scale: 3000.0, noise_variance: 1e-16 };
    let family = KernelFamily::SquaredExponential;
    let refused = profiled_log_likelihood_with(&data, family, 1.0, h, &Default::default(), LikelihoodMethod::Levinson);
    assert!(refused.is_err(), "Levinson accepted a numerically singular K'");
    let auto = profiled_log_likelihood(&data, family, 1.0, h, &Default::default()).unwrap();
    let dense = eval(&data, family, h, LikelihoodMethod::Dense);
    assert_eq!(auto.method, LikelihoodMethod::Dense);
    assert!(auto.jitter > 0.0, "the fallback should have needed jitter");
    // The fallback is the dense path itself.
    agree(&auto, &dense, 1e-15, "fallback");
}

#[test]
fn a_fit_through_either_path_finds_the_same_optimum() {
    let truth =
        common::truth(KernelFamily::Matern52, Hyperparameters { length_scale: 6.0, noise_variance: 0.1 }, 150, 2);
    let reps = common::sample(&truth, 6, 33);
    let fit = |method| {
        MvgpSettings { family: KernelFamily::Matern52, method, ..Default::default() }
            .check()
            .unwrap()
            .fit(&reps)
            .unwrap()
    };
    let (fast, dense) = (fit(LikelihoodMethod::Auto), fit(LikelihoodMethod::Dense));
    let (a, b) = (fast.hyperparameters().to_log(), dense.hyperparameters().to_log());
    // Both stop within the gradient tolerance of the same optimum.
    assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5, "{a:?} vs {b:?}");
    assert!(common::rel_frobenius(&fast.sigma(), &dense.sigma()) < 1e-5);
}
