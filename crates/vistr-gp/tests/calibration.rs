//! On fresh samples from a fitted model, the one-step statistic `g_t` is
//! `χ²_J`: checked through the exceedance rate of the `0.995` quantile and
//! the mean of `g_t`.
//!
//! With `n` scored frames the number of exceedances is Binomial(n, 0.005)
//! (the innovations of a Gaussian process are independent across frames for
//! the full conditioning set); the test allows 4 standard deviations. The
//! mean of `g_t` is `J` with standard error `sqrt(2J/n)`; 4 of those allowed.

mod common;

use vistr_gp::{
    Hyperparameters, KernelFamily, MvgpSettings, OneStepConfig, OneStepPredictor, Window,
    chi2_threshold, score_cycle,
};

#[test]
fn one_step_statistic_is_chi_square() {
    let (n_train, t, j) = (10, 300, 4);
    let truth = common::truth(
        KernelFamily::Matern52,
        Hyperparameters {
            length_scale: 12.0,
            noise_variance: 0.05,
        },
        t,
        j,
    );
    let fitted = MvgpSettings {
        family: KernelFamily::Matern52,
        ..Default::default()
    }
    .check()
    .unwrap()
    .fit(&common::sample(&truth, n_train, 1))
    .unwrap();
    // Fresh cycles from the fitted model itself.
    let fresh = common::sample(&fitted, 60, 2);
    let alpha = 0.005;
    let q = chi2_threshold(alpha, j).unwrap();
    for window in [Window::All, Window::Last(50)] {
        let mut p = fitted
            .one_step(&OneStepConfig {
                window,
                extra_frames: 0,
            })
            .unwrap();
        let mut g = Vec::new();
        for cycle in &fresh {
            g.extend(
                score_cycle(&mut p, cycle.as_ref())
                    .unwrap()
                    .iter()
                    .map(|s| s.mahalanobis),
            );
        }
        let n = g.len() as f64;
        let exceed = g.iter().filter(|&&x| x > q).count() as f64;
        let sd = (n * alpha * (1.0 - alpha)).sqrt();
        assert!(
            (exceed - n * alpha).abs() < 4.0 * sd,
            "{window:?}: {exceed} exceedances of {q:.3} in {n} frames, expected {:.1} ± {sd:.1}",
            n * alpha
        );
        let mean = g.iter().sum::<f64>() / n;
        let se = (2.0 * j as f64 / n).sqrt();
        assert!(
            (mean - j as f64).abs() < 4.0 * se,
            "{window:?}: mean g {mean} vs {j} (se {se})"
        );
        // The empirical 0.995 quantile itself, within 5 % of χ²_J's.
        g.sort_by(f64::total_cmp);
        let emp = g[((1.0 - alpha) * n) as usize];
        assert!(
            (emp / q - 1.0).abs() < 0.05,
            "{window:?}: quantile {emp} vs {q}"
        );
        assert_eq!(p.next_frame(), t);
    }
}
