//! The maximum-likelihood fit at the paper's size (N = 10, T = 634, J = 6),
//! and one profiled-likelihood evaluation (one Cholesky and inverse of the
//! 634 × 634 `K'`), on data sampled from a known MVGP with a fixed seed.
//!
//! `RAYON_NUM_THREADS=2 cargo bench -p vistr-gp --bench fit`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vistr_gp::{Centered, Hyperparameters, KernelFamily, Mvgp, MvgpSettings, profiled_log_likelihood};

fn sampled(n: usize, t: usize, j: usize) -> Vec<Mat<f64>> {
    let sigma = Mat::from_fn(j, j, |r, c| if r == c { 1.0 } else { 0.2 });
    let mean = Mat::from_fn(t, j, |r, c| ((r as f64) / 40.0 + c as f64).sin());
    let truth = Mvgp::new(
        KernelFamily::SquaredExponential,
        Hyperparameters { length_scale: 15.0, noise_variance: 0.05 },
        1.0,
        mean,
        sigma,
    )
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
        group.bench_with_input(BenchmarkId::new("likelihood_and_gradient", &id), &data, |b, data| {
            b.iter(|| {
                profiled_log_likelihood(data, KernelFamily::SquaredExponential, 1.0, at, &Default::default())
                    .expect("likelihood")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
