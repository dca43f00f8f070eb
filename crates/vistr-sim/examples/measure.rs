//! Footprint of the replay attacks and generation time of a preset.
//!
//! `RAYON_NUM_THREADS=2 cargo run --release -p vistr-sim --example measure -- paper [OUT_DIR]`
//! prints, per severity, the largest joint deviation and the most differing frame's pixel count,
//! then (if OUT_DIR is given) generates the whole preset there and prints the wall time.

use std::time::Instant;

use vistr_sim::{PAPER_SEVERITIES_CM, Preset, SimConfig, Simulator, attack_signature, simulate};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let preset: Preset = args.next().as_deref().unwrap_or("paper").parse()?;
    let out = args.next();
    let config = SimConfig::preset(preset);
    let sim = Simulator::new(config.clone())?;
    let names = sim.body().robot().joint_names();
    println!("severity_cm  max_joint_dev_deg  joint  max_differing_px  at_frame  frames_differing");
    for sev in PAPER_SEVERITIES_CM {
        let s = attack_signature(&sim, sev)?;
        println!(
            "{:>11}  {:>17.4}  {:>5}  {:>16}  {:>8}  {:>16}",
            sev,
            s.max_joint_deviation_deg,
            names[s.max_joint],
            s.max_differing_pixels,
            s.max_pixels_frame,
            s.frames_with_difference
        );
    }
    if let Some(out) = out {
        let threads = rayon::current_num_threads();
        let start = Instant::now();
        let summary = simulate(config, 1, std::path::Path::new(&out), |_| {})?;
        let secs = start.elapsed().as_secs_f64();
        println!(
            "generated {} runs, {} frames in {:.1} s on {threads} threads ({:.2} ms/frame)",
            summary.runs,
            summary.frames,
            secs,
            1e3 * secs / summary.frames as f64
        );
    }
    Ok(())
}
