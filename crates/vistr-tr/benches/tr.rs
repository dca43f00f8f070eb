//! Tensor-regression benchmarks at the paper's scale (N = 10 cycles of
//! T = 634 frames, 480 x 640 masks, 6 joints), on the synthetic capsule arm.
//!
//! Run with `cargo xtask bench -p vistr-tr` (2 threads) or
//! `RAYON_NUM_THREADS=2 cargo bench -p vistr-tr`.

use std::hint::black_box;

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use vistr_data::{Angles, Mask};
use vistr_tr::{GramAccumulator, MaskBasis, ModeRank, SyntheticArm, TrSettings, project_all};

const RUNS: usize = 10;

fn paper_data() -> (Vec<Mask>, Angles) {
    let arm = SyntheticArm::paper_scale();
    let mut masks = Vec::new();
    let mut angles = Angles::from_rows(arm.joints, Vec::new());
    for run in 0..RUNS {
        let (m, a) = arm.run(run);
        masks.extend(m);
        angles.append(&a);
    }
    (masks, angles)
}

fn fit(c: &mut Criterion) {
    let (masks, angles) = paper_data();
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    group.throughput(Throughput::Elements(masks.len() as u64));
    let id = format!("N{RUNS}_T634_480x640");
    group.bench_function(BenchmarkId::new("gram", &id), |b| {
        b.iter(|| GramAccumulator::from_masks(480, 640, black_box(&masks)).unwrap().finish())
    });
    let grams = GramAccumulator::from_masks(480, 640, &masks).unwrap().finish();
    let basis = MaskBasis::from_grams(&grams, ModeRank::Energy(0.95), ModeRank::Energy(0.95)).unwrap();
    group.bench_function(BenchmarkId::new("project", &id), |b| {
        b.iter(|| project_all(&basis, black_box(&masks)).unwrap())
    });
    let frames = project_all(&basis, &masks).unwrap();
    let settings = TrSettings::default().check().unwrap();
    group.bench_function(BenchmarkId::new("als", &id), |b| {
        b.iter_batched(
            || (basis.clone(), frames.clone()),
            |(basis, frames)| settings.fit_projected(basis, frames, &angles).unwrap(),
            BatchSize::LargeInput,
        )
    });
    group.bench_function(BenchmarkId::new("full", &id), |b| {
        b.iter(|| settings.fit(black_box(&masks), &angles).unwrap())
    });
    group.finish();
}

fn predict(c: &mut Criterion) {
    let (masks, angles) = SyntheticArm::paper_scale().run(0);
    let model = TrSettings::default().check().unwrap().fit(&masks, &angles).unwrap();
    let mut group = c.benchmark_group("predict");
    group.throughput(Throughput::Elements(masks.len() as u64));
    let mut out = vec![0.0; 6];
    group.bench_function(BenchmarkId::new("one_thread", "480x640"), |b| {
        b.iter(|| {
            for mask in &masks {
                model.predict_into(black_box(mask), &mut out).unwrap();
            }
            black_box(out[0])
        })
    });
    group.bench_function(BenchmarkId::new("batch_rayon", "480x640"), |b| {
        b.iter(|| model.predict_batch(black_box(&masks)).unwrap())
    });
    group.finish();
}

criterion_group!(benches, fit, predict);
criterion_main!(benches);
