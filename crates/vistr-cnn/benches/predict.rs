//! CNN inference per frame at the paper's mask size, with the evaluation's
//! input downsampling (`CnnSettings::for_width`): the block average of the
//! bit-packed mask and the forward pass, one frame and a batch.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use vistr_cnn::CnnSettings;
use vistr_data::{Angles, Mask};

/// A disc of foreground at a position that follows `t`, with two "angles".
fn frame(t: usize) -> (Mask, Vec<f64>) {
    let (cx, cy) = (160.0 + 3.0 * t as f64, 240.0 + 40.0 * (t as f64 / 9.0).sin());
    let mask = Mask::from_fn(480, 640, |r, c| (r as f64 - cy).powi(2) + (c as f64 - cx).powi(2) < 80.0f64.powi(2));
    (mask, vec![cx, cy])
}

fn bench_predict(c: &mut Criterion) {
    let (masks, angles): (Vec<Mask>, Vec<Vec<f64>>) = (0..64).map(frame).unzip();
    let angles = Angles::from_frames(2, angles.iter().map(Vec::as_slice));
    // Inference costs the same whatever the weights: a short training will do.
    let settings = CnnSettings { max_epochs: 1, frame_stride: 1, ..CnnSettings::for_width(640) };
    let model = settings.check().unwrap().fit(masks.iter().cloned(), &angles, |_| {}).expect("training");
    let mut group = c.benchmark_group("cnn_predict");
    group.bench_function(BenchmarkId::new("one_frame", "480x640"), |b| {
        b.iter(|| model.predict(black_box(&masks[0])).expect("predict"))
    });
    group.throughput(Throughput::Elements(masks.len() as u64));
    group.bench_function(BenchmarkId::new("batch_64", "480x640"), |b| {
        b.iter(|| model.predict_batch(black_box(&masks)).expect("predict"))
    });
    group.finish();
}

criterion_group!(benches, bench_predict);
criterion_main!(benches);
