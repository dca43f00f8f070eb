//! Reading a paper-scale dataset: cold (decoding PNGs) against warm (the
//! packed cache). The dataset is generated here, 2,000 frames of 480 x 640,
//! so nothing large is committed. Frames/s are reported as throughput.

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use vistr_data::{
    AngleUnit, CacheLocation, Dataset, DatasetInfo, DatasetWriter, Frame, Mask, OpenOptions, RunInfo, RunKind, Split,
};

const HEIGHT: usize = 480;
const WIDTH: usize = 640;
const RUNS: usize = 4;
const FRAMES_PER_RUN: usize = 500;

/// A robot-like silhouette: a base disc and two moving thick segments.
fn silhouette(k: usize) -> Mask {
    let phase = k as f64 / 80.0;
    let (bx, by) = (320.0, 300.0);
    let (ex, ey) = (bx + 120.0 * phase.cos(), by - 100.0 * phase.sin().abs() - 40.0);
    let (tx, ty) = (ex + 90.0 * (1.7 * phase).cos(), ey + 60.0 * (1.3 * phase).sin());
    let near_segment = |x: f64, y: f64, (ax, ay): (f64, f64), (cx, cy): (f64, f64), radius: f64| {
        let (dx, dy) = (cx - ax, cy - ay);
        let t = (((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        let (px, py) = (ax + t * dx - x, ay + t * dy - y);
        px * px + py * py <= radius * radius
    };
    Mask::from_fn(HEIGHT, WIDTH, |row, col| {
        let (x, y) = (col as f64, row as f64);
        (x - bx).powi(2) + (y - by).powi(2) <= 45.0f64.powi(2)
            || near_segment(x, y, (bx, by), (ex, ey), 28.0)
            || near_segment(x, y, (ex, ey), (tx, ty), 20.0)
    })
}

fn write_dataset(root: &Path) {
    let info = DatasetInfo {
        robot: "bench".into(),
        joints: ["s", "l", "u", "r", "b", "t"].iter().map(|s| s.to_string()).collect(),
        angle_unit: AngleUnit::Deg,
        fps: 30.0,
        height: HEIGHT,
        width: WIDTH,
        cycle_length: FRAMES_PER_RUN,
        object_ids: None,
    };
    let mut writer = DatasetWriter::create(root, info).expect("create the bench dataset");
    for r in 0..RUNS {
        let mut run = writer
            .run(RunInfo {
                id: format!("nominal-{r:02}"),
                kind: RunKind::Nominal { split: Split::Fit },
                cycles: 1,
                fault: None,
            })
            .expect("start a run");
        let frames: Vec<Frame> = (0..FRAMES_PER_RUN)
            .map(|k| Frame {
                time_s: k as f64 / 30.0,
                reported: vec![0.01 * k as f64; 6],
                truth: None,
                mask: silhouette(k + 37 * r),
            })
            .collect();
        run.write_frames(&frames).expect("write frames");
        run.finish().expect("finish the run");
    }
    writer.finish().expect("finish the dataset");
}

fn read_all(root: &Path, cache: CacheLocation) -> usize {
    let dataset = Dataset::load(root, &OpenOptions { cache }).expect("the bench dataset opens");
    dataset.runs().iter().flat_map(|run| run.masks()).map(|m| m.expect("a valid mask").count_ones()).sum()
}

fn bench_read(c: &mut Criterion) {
    let folder = tempfile::tempdir().expect("a temporary folder");
    let root = folder.path().join("bench-dataset");
    write_dataset(&root);
    let cache = folder.path().join("cache");
    // Warm the cache once, then check both paths read the same pixels.
    let cold = read_all(&root, CacheLocation::Off);
    assert_eq!(read_all(&root, CacheLocation::Folder(cache.clone())), cold);

    let mut group = c.benchmark_group("read_dataset_480x640");
    group.sample_size(10);
    group.throughput(Throughput::Elements((RUNS * FRAMES_PER_RUN) as u64));
    group.bench_function("cold_png", |b| b.iter(|| read_all(&root, CacheLocation::Off)));
    group.bench_function("warm_cache", |b| b.iter(|| read_all(&root, CacheLocation::Folder(cache.clone()))));
    group.finish();
}

criterion_group!(benches, bench_read);
criterion_main!(benches);
