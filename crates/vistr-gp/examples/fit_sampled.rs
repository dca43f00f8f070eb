//! Samples replications from a known MVGP, fits one by maximum likelihood and
//! prints the recovered parameters next to the true ones.
//!
//! `cargo run --release -p vistr-gp --example fit_sampled [N T J]`
//! (defaults: the paper's N = 10, T = 634, J = 6).

use std::time::Instant;

use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vistr_gp::{
    Hyperparameters, KernelFamily, Metrics, Mvgp, MvgpParameters, MvgpSettings, OneStepConfig, SigmaEstimate, Window,
    chi2_threshold, score_cycle,
};

fn arg(i: usize, default: usize) -> usize {
    std::env::args().nth(i).map(|s| s.parse().expect("N, T and J must be positive integers")).unwrap_or(default)
}

fn main() -> vistr_gp::Result<()> {
    let (n, t, j) = (arg(1, 10), arg(2, 634), arg(3, 6));
    let true_hyper = Hyperparameters { length_scale: 15.0, noise_variance: 0.05 };
    let true_sigma =
        Mat::from_fn(
            j,
            j,
            |r, c| {
                if r == c { 0.5 + 0.1 * r as f64 } else { 0.15 * (-((r as f64) - (c as f64)).abs()).exp() }
            },
        );
    let mean = Mat::from_fn(t, j, |r, c| ((r as f64) / 50.0 + c as f64).sin());
    let truth = Mvgp::new(MvgpParameters {
        family: KernelFamily::SquaredExponential,
        hyperparameters: true_hyper,
        step: 1.0,
        mean,
        sigma: true_sigma.clone(),
    })?;
    let dist = truth.distribution()?;
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let train: Vec<Mat<f64>> = (0..n).map(|_| dist.sample(&mut rng)).collect();

    let settings = MvgpSettings { sigma_estimate: SigmaEstimate::Unbiased, ..Default::default() }.check()?;
    let started = Instant::now();
    let model = settings.fit(&train)?;
    let elapsed = started.elapsed();
    let h = model.hyperparameters();
    let report = model.report().expect("a fitted model has a report");

    println!("fit of N = {n}, T = {t}, J = {j} in {:.3} s", elapsed.as_secs_f64());
    println!(
        "  {} L-BFGS iterations, {} likelihood evaluations ({:?} path at the optimum), {}; jitter {:e}",
        report.iterations, report.evaluations, report.method, report.termination, report.jitter
    );
    println!("  start            ℓ = {:8.4}  σ² = {:.5}", report.initial.length_scale, report.initial.noise_variance);
    println!("  true             ℓ = {:8.4}  σ² = {:.5}", true_hyper.length_scale, true_hyper.noise_variance);
    println!("  recovered        ℓ = {:8.4}  σ² = {:.5}", h.length_scale, h.noise_variance);
    println!("  log-likelihood   {:.3}", model.log_likelihood().expect("fitted"));
    let sigma = model.sigma();
    println!("  Σ (recovered / true):");
    for r in 0..j {
        let row: Vec<String> = (0..j).map(|c| format!("{:7.4}/{:7.4}", sigma[(r, c)], true_sigma[(r, c)])).collect();
        println!("    {}", row.join("  "));
    }

    // How the fitted model scores fresh nominal cycles.
    let threshold = chi2_threshold(0.005, j)?;
    let mut predictor = model.one_step(&OneStepConfig { window: Window::Last(50), ..Default::default() })?;
    let mut scores = Vec::new();
    for _ in 0..20 {
        scores.extend(score_cycle(&mut predictor, dist.sample(&mut rng).as_ref())?);
    }
    let alarms = scores.iter().filter(|s| s.mahalanobis > threshold).count();
    let m = Metrics::from_scores(&scores).expect("frames were scored");
    println!(
        "20 fresh cycles, window 50: NLL {:.4}, log-VOL {:.4}, {alarms} of {} frames above the 0.995 χ²_{j} quantile {threshold:.3}",
        m.nll,
        m.log_vol,
        scores.len()
    );
    Ok(())
}
