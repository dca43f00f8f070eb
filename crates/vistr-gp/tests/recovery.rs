//! Maximum likelihood recovers the parameters of a known MVGP from sampled
//! data.
//!
//! Tolerances, from the effective sample size (about `N T J / ℓ` roughly
//! independent stretches): length scale within 10 %, noise variance within
//! 20 %, `Σ` within 15 % in relative Frobenius norm. With the empirical mean
//! the maximum-likelihood `Σ̂` estimates `(N − 1)/N · Σ`; the unbiased
//! estimate estimates `Σ`. Both are checked.

mod common;

use vistr_gp::{Hyperparameters, KernelFamily, MvgpSettings, SigmaEstimate};

fn recover(n: usize, t: usize, j: usize, seed: u64) {
    let truth_h = Hyperparameters { length_scale: 15.0, noise_variance: 0.05 };
    let truth = common::truth(KernelFamily::SquaredExponential, truth_h, t, j);
    let reps = common::sample(&truth, n, seed);
    let ml = MvgpSettings::default().check().unwrap().fit(&reps).unwrap();
    let unbiased = MvgpSettings { sigma_estimate: SigmaEstimate::Unbiased, ..Default::default() }
        .check()
        .unwrap()
        .fit(&reps)
        .unwrap();
    let h = ml.hyperparameters();
    let report = ml.report().unwrap();
    assert!(
        (h.length_scale / truth_h.length_scale - 1.0).abs() < 0.10,
        "length scale {} vs {} ({report:?})",
        h.length_scale,
        truth_h.length_scale
    );
    assert!(
        (h.noise_variance / truth_h.noise_variance - 1.0).abs() < 0.20,
        "noise variance {} vs {} ({report:?})",
        h.noise_variance,
        truth_h.noise_variance
    );
    assert_eq!(unbiased.hyperparameters(), h);
    let sigma = truth.sigma();
    let mut shrunk = sigma.clone();
    shrunk *= faer::Scale((n as f64 - 1.0) / n as f64);
    let e_ml = common::rel_frobenius(&ml.sigma(), &shrunk);
    let e_unb = common::rel_frobenius(&unbiased.sigma(), &sigma);
    assert!(e_ml < 0.15, "ML Sigma off by {e_ml}");
    assert!(e_unb < 0.15, "unbiased Sigma off by {e_unb}");
    // The optimum is a stationary point of the profiled likelihood.
    let g = report.gradient;
    let scale = (n * t * j) as f64;
    assert!(g[0].abs() / scale < 1e-5 && g[1].abs() / scale < 1e-5, "{report:?}");
}

#[test]
fn recovers_parameters_small() {
    recover(10, 200, 3, 5);
}

/// The paper's size (N = 10, T = 634, J = 6).
#[test]
fn recovers_parameters_paper_size() {
    recover(10, 634, 6, 6);
}
