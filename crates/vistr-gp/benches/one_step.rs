//! One-step prediction plus the Mahalanobis statistic, per frame, for a
//! 634-frame cycle with J = 6: the MVGP with a 50-frame window (the target),
//! with all earlier frames, and the i.i.d. baseline.
//!
//! `RAYON_NUM_THREADS=2 cargo bench -p vistr-gp --bench one_step`
//! (criterion reports time per cycle and, through the throughput, per frame).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use faer::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vistr_gp::gaussian::IidSettings;
use vistr_gp::{Hyperparameters, KernelFamily, Mvgp, MvgpParameters, OneStepConfig, OneStepPredictor, Window};

const T: usize = 634;
const J: usize = 6;

fn bench_one_step(c: &mut Criterion) {
    let sigma = Mat::from_fn(J, J, |r, c| if r == c { 1.0 } else { 0.2 });
    let mean = Mat::from_fn(T, J, |r, c| ((r as f64) / 40.0 + c as f64).sin());
    let model = Mvgp::new(MvgpParameters {
        family: KernelFamily::SquaredExponential,
        hyperparameters: Hyperparameters { length_scale: 15.0, noise_variance: 0.05 },
        step: 1.0,
        mean,
        sigma,
    })
    .expect("valid model");
    let dist = model.distribution().expect("distribution");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cycle = dist.sample(&mut rng);
    let rows: Vec<Vec<f64>> = (0..T).map(|t| (0..J).map(|j| cycle[(t, j)]).collect()).collect();
    let train: Vec<Mat<f64>> = (0..4).map(|_| dist.sample(&mut rng)).collect();
    let iid = IidSettings::default().check().expect("iid settings").fit(&train).expect("iid");

    let mut group = c.benchmark_group("one_step_cycle_T634_J6");
    group.throughput(Throughput::Elements(T as u64));
    for (name, window) in [("mvgp_window50", Window::Last(50)), ("mvgp_all", Window::All)] {
        let mut p = model.one_step(&OneStepConfig { window, ..Default::default() }).expect("predictor");
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                p.reset();
                let mut acc = 0.0;
                for r in &rows {
                    acc += p.step(r).expect("step").mahalanobis;
                }
                acc
            })
        });
    }
    let mut p = iid.one_step(&OneStepConfig::default()).expect("iid predictor");
    group.bench_function(BenchmarkId::from_parameter("iid"), |b| {
        b.iter(|| {
            p.reset();
            let mut acc = 0.0;
            for r in &rows {
                acc += p.step(r).expect("step").mahalanobis;
            }
            acc
        })
    });
    group.finish();
}

criterion_group!(benches, bench_one_step);
criterion_main!(benches);
