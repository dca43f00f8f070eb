//! Writes the contact sheet of a preset: `cargo run --release -p vistr-sim --example preview -- [paper|small] [OUT.png]`.

use vistr_sim::{Preset, SimConfig, Simulator, write_preview};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let preset: Preset = args.next().as_deref().unwrap_or("paper").parse()?;
    let out = args.next().unwrap_or_else(|| "preview.png".into());
    let sim = Simulator::new(SimConfig::preset(preset))?;
    for col in write_preview(&sim, 5.0, std::path::Path::new(&out))? {
        println!("{:?}: {} px, {} differ at 5 cm", col.phase, col.nominal_pixels, col.differing_pixels);
    }
    // Where the arm goes in the image over one noise-free cycle.
    let trace = sim.trace(0, 0)?;
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for (q, g) in trace.truth.rows().zip(&trace.grip) {
        for (r, c) in sim.render_clean(q, *g).iter_ones() {
            (r0, r1, c0, c1) = (r0.min(r), r1.max(r), c0.min(c), c1.max(c));
        }
    }
    println!("silhouettes of cycle 0 span rows {r0}..={r1}, columns {c0}..={c1}");
    println!("wrote {out}");
    Ok(())
}
