//! Where a frame's time goes: `cargo run --release -p vistr-sim --example timing [-- PRESET]`
//! (default `paper`; `paper-sam` shows the cost of its multi-frame tracker noise).

use std::time::Instant;

use vistr_sim::{Preset, SimConfig, Simulator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let preset: Preset = std::env::args().nth(1).as_deref().unwrap_or("paper").parse()?;
    let mut cfg = SimConfig::preset(preset);
    cfg.runs.truncate(1);
    let sim = Simulator::new(cfg)?;
    let t0 = Instant::now();
    let trace = sim.trace(0, 1)?;
    let n = trace.len();
    let t_trace = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let clean: Vec<_> = (0..n).map(|k| sim.render_clean(trace.truth.frame(k), trace.grip[k])).collect();
    let t_render = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let noisy: Vec<_> = (0..n).map(|k| sim.frame_mask(&trace, 0, k, 1)).collect::<Result<_, _>>()?;
    let t_noisy = t2.elapsed().as_secs_f64();
    let t3 = Instant::now();
    let mut bytes = 0;
    for m in &noisy {
        bytes += vistr_data::encode_mask_png(m).len();
    }
    let t_png = t3.elapsed().as_secs_f64();
    let t4 = Instant::now();
    for k in (0..n).step_by(32) {
        let shapes = sim.body().shapes(trace.truth.frame(k), trace.grip[k], &nalgebra::Isometry3::identity());
        std::hint::black_box(vistr_sim::render_brute_force(&shapes, sim.camera()));
    }
    println!("brute force {:.3} ms/frame", 1e3 * t4.elapsed().as_secs_f64() / n.div_ceil(32) as f64);
    let t5 = Instant::now();
    for m in &clean {
        std::hint::black_box(vistr_sim::boundary(m));
    }
    println!("boundary {:.3} ms/frame", 1e3 * t5.elapsed().as_secs_f64() / n as f64);
    let px: usize = clean.iter().map(|m| m.count_ones()).sum();
    println!(
        "{n} frames on {} threads: trace {:.3} ms/frame, render {:.3}, render+noise {:.3}, png {:.3} ms/frame ({} B/frame), mean {} px",
        rayon::current_num_threads(),
        1e3 * t_trace / n as f64,
        1e3 * t_render / n as f64,
        1e3 * t_noisy / n as f64,
        1e3 * t_png / n as f64,
        bytes / n,
        px / n
    );
    Ok(())
}
