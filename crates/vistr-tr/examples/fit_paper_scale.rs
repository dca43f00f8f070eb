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

use vistr_tr::{SyntheticArm, TrSettings};

fn main() -> Result<(), vistr_tr::TrError> {
    let arm = SyntheticArm::paper_scale();
    let start = Instant::now();
    let mut masks = Vec::new();
    let mut angles = Vec::new();
    for run in 0..10 {
        let (m, a) = arm.run(run);
        masks.extend(m);
        angles.extend(a);
    }
    let generated = start.elapsed();
    let start = Instant::now();
    let model = TrSettings::default().fit(&masks, &angles, arm.joints)?;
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
    Ok(())
}
