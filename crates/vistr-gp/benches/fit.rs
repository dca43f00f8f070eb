//! The maximum-likelihood fit at the paper's size (N = 10, T = 634, J = 6),
//! and one profiled-likelihood evaluation (the default Levinson–Durbin path
//! and the dense Cholesky reference for the 634 × 634 `K'`), on data sampled
//! from a known MVGP with a fixed seed.
//!
//! `RAYON_NUM_THREADS=2 cargo bench -p vistr-gp --bench fit`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vistr_gp::{
    Centered, Hyperparameters, KernelFamily, LikelihoodMethod, Mvgp, MvgpParameters, MvgpSettings,
    profiled_log_likelihood_with,
};

fn sampled(n: usize, t: usize, j: usize) -> Vec<Mat<f64>> {
    let sigma = Mat::from_fn(j, j, |r, c| if r == c { 1.0 } else { 0.2 });
    let mean = Mat::from_fn(t, j, |r, c| ((r as f64) / 40.0 + c as f64).sin());
    let truth = Mvgp::new(MvgpParameters {
        family: KernelFamily::SquaredExponential,
        hyperparameters: Hyperparameters { length_scale: 15.0, noise_variance: 0.05 },
        step: 1.0,
        mean,
        sigma,
    })
    .expect("valid model");
    let dist = truth.distribution().expect("distribution");
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    (0..n).map(|_| dist.sample(&mut rng)).collect()
}

fn bench_fit(c: &mut Criterion) {
    let mut group = c.benchmark_group("mvgp_fit");
    group.sample_size(20);
    for &(n, t, j) in &[(10usize, 300usize, 6usize), (10, 634, 6)] {
        let reps = sampled(n, t, j);
        let settings = MvgpSettings::default().check().expect("settings");
        let id = format!("N{n}_T{t}_J{j}");
        group.bench_with_input(BenchmarkId::new("fit", &id), &reps, |b, reps| {
            b.iter(|| settings.fit(reps).expect("fit"))
        });
        let data = Centered::empirical(&reps).expect("data");
        let at = Hyperparameters { length_scale: 12.0, noise_variance: 0.1 };
        for (name, method) in [
            ("likelihood_and_gradient", LikelihoodMethod::Auto),
            ("likelihood_and_gradient_dense", LikelihoodMethod::Dense),
        ] {
            group.bench_with_input(BenchmarkId::new(name, &id), &data, |b, data| {
                b.iter(|| {
                    let family = KernelFamily::SquaredExponential;
                    profiled_log_likelihood_with(data, family, 1.0, at, &Default::default(), method)
                        .expect("likelihood")
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
