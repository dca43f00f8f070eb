//! One full fit at paper scale (N = 10 runs of T = 634 frames, 480 x 640, 6
//! joints) on the synthetic capsule arm, for measuring time and peak memory:
//!
//! ```text
//! cargo build --release -p vistr-tr --example fit_paper_scale
//! RAYON_NUM_THREADS=2 /usr/bin/time -v target/release/examples/fit_paper_scale
//! ```
//!
//! The masks are generated first (about 240 MB bit-packed, as a loaded
//! dataset would hold them); the printed fit time covers Gram accumulation,
//! eigendecompositions, projection and ALS.

use std::time::Instant;

use vistr_data::Angles;
use vistr_tr::{SyntheticArm, TrSettings};

fn main() -> Result<(), vistr_tr::TrError> {
    let arm = SyntheticArm::paper_scale();
    let start = Instant::now();
    let mut masks = Vec::new();
    let mut angles = Angles::from_rows(arm.joints, Vec::new());
    for run in 0..10 {
        let (m, a) = arm.run(run);
        masks.extend(m);
        angles.append(&a);
    }
    let generated = start.elapsed();
    let start = Instant::now();
    let model = TrSettings::default().check()?.fit(&masks, &angles)?;
    let fitted = start.elapsed();
    let report = model.report();
    println!(
        "{} frames generated in {:.2} s; fit in {:.2} s: P = {}, Q = {} (kept {:.3}, {:.3}), ALS {} sweeps, converged {}",
        masks.len(),
        generated.as_secs_f64(),
        fitted.as_secs_f64(),
        report.rank_h,
        report.rank_w,
        report.kept_share_h,
        report.kept_share_w,
        report.iterations,
        report.converged
    );
    // Single-thread prediction over every frame, wall clock and this thread's CPU time.
    // Best of 5 passes over all frames (the machine may be shared).
    let mut out = vec![0.0; arm.joints];
    let mut checksum = 0.0;
    let (mut best_wall, mut best_cpu) = (0.0f64, 0.0f64);
    for _ in 0..5 {
        let (wall, cpu) = (Instant::now(), thread_cpu_seconds());
        for mask in &masks {
            model.predict_into(mask, &mut out)?;
            checksum += out[0];
        }
        let (wall, cpu) = (wall.elapsed().as_secs_f64(), thread_cpu_seconds() - cpu);
        best_wall = best_wall.max(masks.len() as f64 / wall);
        best_cpu = best_cpu.max(masks.len() as f64 / cpu);
    }
    println!(
        "prediction, one thread, best of 5 passes: {best_wall:.0} frames/s wall, {best_cpu:.0} frames/s of CPU time (checksum {checksum:.3})"
    );
    Ok(())
}

/// This thread's CPU time from /proc (Linux), or NaN elsewhere.
fn thread_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/thread-self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesised command name: utime and stime are the 12th and 13th.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11).and_then(|u| u.parse::<f64>().ok()).unwrap_or(f64::NAN)
        + fields.get(12).and_then(|s| s.parse::<f64>().ok()).unwrap_or(f64::NAN);
    ticks / 100.0
}
