//! How the CNN's input downsampling and frame subsampling trade accuracy
//! against training time: the measurement behind the evaluation's defaults.
//!
//! Trains on the even-numbered half of a dataset's fit runs and scores on the
//! other half (out of sample, the detector's hold-out split), for each
//! setting in a small grid, and prints a Markdown table.
//!
//! ```text
//! cargo run --release -p vistr-cnn --example defaults_study -- DATASET [DOWNSAMPLE:STRIDE[:MAX_EPOCHS] ...]
//! ```

use std::time::Instant;

use vistr_cnn::CnnSettings;
use vistr_data::{Angles, CacheLocation, Dataset, Mask, OpenOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let data = args.next().ok_or("usage: defaults_study DATASET [DOWNSAMPLE:STRIDE[:MAX_EPOCHS] ...]")?;
    let grid: Vec<(usize, usize, usize)> = args
        .map(|a| {
            let fields: Vec<usize> =
                a.split(':').map(str::parse).collect::<Result<_, _>>().map_err(|e| format!("{a}: {e}"))?;
            match fields[..] {
                [d, s] => Ok((d, s, 30)),
                [d, s, e] => Ok((d, s, e)),
                _ => Err(format!("{a}: expected DOWNSAMPLE:STRIDE[:EPOCHS]")),
            }
        })
        .collect::<Result<_, String>>()?;
    let dataset = Dataset::load(&data, &OpenOptions { cache: CacheLocation::BesideDataset })
        .map_err(|errors| format!("{data}: {} problem(s), first: {}", errors.len(), errors[0]))?;
    let joints = dataset.info().joint_count();
    let mut train = Vec::new();
    let mut train_angles = Angles::from_rows(joints, Vec::new());
    let mut test: Vec<(Vec<Mask>, Angles)> = Vec::new();
    for (k, run) in dataset.fit_runs().enumerate() {
        let masks = run.masks().collect::<Result<Vec<_>, _>>()?;
        let angles = run.reported().clone();
        if k % 2 == 0 {
            train.extend(masks);
            train_angles.append(&angles);
        } else {
            test.push((masks, angles));
        }
    }
    let width = dataset.info().width;
    let grid = if grid.is_empty() { vec![((width / 40).max(1), 4, 30)] } else { grid };
    println!(
        "| downsample | input | frame stride | epochs (max) | train s | held-out RMSE deg (pooled) | MAE deg | predict us/frame |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (downsample, frame_stride, max_epochs) in grid {
        let settings = CnnSettings { downsample, frame_stride, max_epochs, ..CnnSettings::default() };
        let started = Instant::now();
        let mut epochs = 0;
        let model = settings.check()?.fit(train.iter().cloned(), &train_angles, |_| epochs += 1)?;
        let trained = started.elapsed().as_secs_f64();
        let (mut sq, mut abs, mut n) = (0.0, 0.0, 0usize);
        let started = Instant::now();
        for (masks, angles) in &test {
            for (row, truth) in model.predict_batch(masks)?.rows().zip(angles.rows()) {
                for (e, a) in row.iter().zip(truth) {
                    let d = (e - a).to_degrees();
                    sq += d * d;
                    abs += d.abs();
                    n += 1;
                }
            }
        }
        let per_frame = started.elapsed().as_secs_f64() * 1e6 / (n / joints) as f64;
        let (h, w) = (dataset.info().height.div_ceil(downsample), width.div_ceil(downsample));
        println!(
            "| {downsample} | {h} x {w} | {frame_stride} | {epochs} ({max_epochs}) | {trained:.0} | {:.2} | {:.2} | {per_frame:.0} |",
            (sq / n as f64).sqrt(),
            abs / n as f64
        );
    }
    Ok(())
}
