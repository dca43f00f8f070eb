//! The detector's per-frame cost on 480 x 640 masks, excluding PNG decoding:
//! vision estimate, residual, one-step predictive, statistic, contributions,
//! cycle tracking; for the paper's method (TR + MVGP, per frame) and for the
//! default (TR + phase-indexed residuals along the phase from vision, CUSUM).
//!
//! `cargo xtask bench -p vistr-detect` (or `RAYON_NUM_THREADS=2 cargo bench -p vistr-detect`).
//! The stream itself runs on one thread.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use vistr_detect::{DetectorSettings, FrameInput, ModelInfo, TrainingRun};
use vistr_tr::SyntheticArm;

fn bench_stream(c: &mut Criterion) {
    let arm = SyntheticArm::paper_scale();
    let runs: Vec<TrainingRun> = (0..3)
        .map(|k| {
            let (masks, reported) = arm.run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect();
    let info = ModelInfo {
        robot: "synthetic".into(),
        joints: (1..=arm.joints).map(|j| format!("j{j}")).collect(),
        fps: 30.0,
        height: arm.height,
        width: arm.width,
        object_ids: None,
    };
    let detector = DetectorSettings::paper().fit(info.clone(), &runs, &|_, _, _| {}).expect("fit");
    // Three runs are too few for the default's hold-out split; the stream's
    // cost does not depend on where the residual model's estimates came from.
    let cross_fit = Some(vistr_detect::ResidualSource::CrossFit { folds: None });
    let default = DetectorSettings { residual_source: cross_fit, ..DetectorSettings::default() }
        .fit(info, &runs, &|_, _, _| {})
        .expect("fit");
    let (masks, angles) = arm.run(7);
    let j = arm.joints;
    let mut group = c.benchmark_group("detector");
    group.throughput(Throughput::Elements(masks.len() as u64));
    for (name, detector) in [("stream_cycle/480x640", &detector), ("stream_cycle_default/480x640", &default)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut stream = detector.stream();
                let mut alarms = 0usize;
                for (t, mask) in masks.iter().enumerate() {
                    let reported = angles.frame(t);
                    let report = stream.push(FrameInput { mask, reported, time_s: t as f64 / 30.0 });
                    alarms += usize::from(report.alarm);
                }
                alarms
            })
        });
    }
    // The parts, for comparison: the vision estimate alone, and the mask's
    // foreground count (the plausibility check).
    let estimator = &detector.parts().estimator;
    group.bench_function("estimate_only/480x640", |b| {
        let mut out = vec![0.0; j];
        b.iter(|| {
            for mask in &masks {
                vistr_detect::StateEstimator::estimate_into(estimator, mask, &mut out).expect("estimate");
            }
            out[0]
        })
    });
    group.bench_function("count_ones_only/480x640", |b| b.iter(|| masks.iter().map(|m| m.count_ones()).sum::<usize>()));
    group.finish();
}

criterion_group!(benches, bench_stream);
criterion_main!(benches);
