//! The one-step statistic `g_t` is `χ²_J` where it should be.
//!
//! With `n` scored frames the number of exceedances of the `1 − α` quantile is
//! Binomial(n, α) (the innovations of a Gaussian process are independent
//! across frames for the full conditioning set); the tests allow 4 standard
//! deviations. The mean of `g_t` is `J` with standard error `sqrt(2J/n)`; 4 of
//! those are allowed. The empirical 0.995 quantile must be within 5 % of
//! `χ²_J`'s.

mod common;

use faer::Mat;
use vistr_gp::{
    Hyperparameters, KernelFamily, MeanUncertainty, Mvgp, MvgpSettings, OneStepConfig, OneStepPredictor, SigmaEstimate,
    Window, chi2_threshold, score_cycle,
};

const ALPHA: f64 = 0.005;

fn truth(t: usize, j: usize) -> Mvgp {
    common::truth(KernelFamily::Matern52, Hyperparameters { length_scale: 12.0, noise_variance: 0.05 }, t, j)
}

fn fit(train: &[Mat<f64>], sigma_estimate: SigmaEstimate) -> Mvgp {
    MvgpSettings { family: KernelFamily::Matern52, sigma_estimate, ..Default::default() }
        .check()
        .unwrap()
        .fit(train)
        .unwrap()
}

/// All `g_t` of `cycles` under `model`.
fn statistics(model: &Mvgp, config: OneStepConfig, cycles: &[Mat<f64>]) -> Vec<f64> {
    let mut p = model.one_step(&config).unwrap();
    let mut g = Vec::new();
    for cycle in cycles {
        g.extend(score_cycle(&mut p, cycle.as_ref()).unwrap().iter().map(|s| s.mahalanobis));
        assert_eq!(p.next_frame(), cycle.nrows());
    }
    g
}

/// (exceedances, expected, standard deviation).
fn exceedances(g: &[f64], j: usize) -> (f64, f64, f64) {
    let q = chi2_threshold(ALPHA, j).unwrap();
    let n = g.len() as f64;
    let e = g.iter().filter(|&&x| x > q).count() as f64;
    (e, n * ALPHA, (n * ALPHA * (1.0 - ALPHA)).sqrt())
}

#[track_caller]
fn assert_chi_square(mut g: Vec<f64>, j: usize, what: &str) {
    let (e, want, sd) = exceedances(&g, j);
    assert!((e - want).abs() < 4.0 * sd, "{what}: {e} exceedances, expected {want:.1} ± {sd:.1}");
    let n = g.len() as f64;
    let mean = g.iter().sum::<f64>() / n;
    let se = (2.0 * j as f64 / n).sqrt();
    assert!((mean - j as f64).abs() < 4.0 * se, "{what}: mean g {mean} vs {j} (se {se})");
    g.sort_by(f64::total_cmp);
    let q = chi2_threshold(ALPHA, j).unwrap();
    let emp = g[((1.0 - ALPHA) * n) as usize];
    assert!((emp / q - 1.0).abs() < 0.05, "{what}: quantile {emp} vs {q}");
}

/// The check: fresh samples from the fitted model itself, whose mean
/// is exactly the model's mean (so no mean uncertainty).
#[test]
fn one_step_statistic_is_chi_square_on_samples_of_the_fitted_model() {
    let (t, j) = (300, 4);
    let fitted = fit(&common::sample(&truth(t, j), 10, 1), SigmaEstimate::MaximumLikelihood);
    let fresh = common::sample(&fitted, 60, 2);
    for window in [Window::All, Window::Last(50)] {
        let config = OneStepConfig { window, mean_uncertainty: MeanUncertainty::Ignore, ..Default::default() };
        assert_chi_square(statistics(&fitted, config, &fresh), j, &format!("{window:?}"));
    }
}

/// What a detector meets: new cycles from the process that produced the
/// training data. Calibrated with the unbiased `Σ̂` and the mean uncertainty
/// included; the paper's literal predictive over-alarms.
#[test]
fn one_step_statistic_is_chi_square_on_new_cycles_of_the_process() {
    let (t, j) = (300, 4);
    let truth = truth(t, j);
    let fitted = fit(&common::sample(&truth, 10, 3), SigmaEstimate::Unbiased);
    let fresh = common::sample(&truth, 60, 4);
    let config = OneStepConfig { window: Window::Last(50), ..Default::default() };
    let g = statistics(&fitted, config, &fresh);
    let (included, want, sd) = exceedances(&g, j);
    assert!((included - want).abs() < 4.0 * sd, "{included} exceedances, expected {want:.1} ± {sd:.1}");
    let literal = fit(&common::sample(&truth, 10, 3), SigmaEstimate::MaximumLikelihood);
    let config = OneStepConfig { mean_uncertainty: MeanUncertainty::Ignore, ..config };
    let (ignored, _, _) = exceedances(&statistics(&literal, config, &fresh), j);
    assert!(
        ignored > included + 4.0 * sd,
        "the literal predictive should over-alarm: {ignored} vs {included} exceedances"
    );
}
