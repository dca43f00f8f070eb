//! Rendering one camera frame of the work-cell (the simulator's hot loop).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use vistr_sim::{Preset, SimConfig, Simulator};

fn render_frame(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_frame");
    for preset in [Preset::Paper, Preset::Small] {
        let sim = Simulator::new(SimConfig::preset(preset)).expect("preset is valid");
        let k = sim.config().camera.intrinsics.clone();
        // A representative pose: halfway down to the pick, arm stretched out.
        let q = sim.key_poses().pick.1;
        group.throughput(Throughput::Elements((k.width * k.height) as u64));
        group.bench_with_input(BenchmarkId::new("exact", format!("{}x{}", k.height, k.width)), &q, |b, q| {
            b.iter(|| black_box(sim.render_clean(black_box(q), 0.5)))
        });
    }
    group.finish();
}

criterion_group!(benches, render_frame);
criterion_main!(benches);
