//! `vistr simulate`: write a simulated work-cell dataset (and a preview sheet).

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use vistr_sim::{Preset, SimConfig};

/// Runs the command: the dataset at `out`, optionally a preview PNG.
pub fn run(out: &Path, preset: Preset, seed: u64, preview: Option<&Path>) -> ExitCode {
    let config = SimConfig::preset(preset);
    if let Some(path) = preview {
        match vistr_sim::preview(config.clone(), path) {
            Ok(_) => println!("wrote the preview sheet {}", path.display()),
            Err(error) => {
                eprintln!("error: cannot write the preview {}: {error}", path.display());
                return ExitCode::FAILURE;
            }
        }
    }
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("simulating {msg:24} {bar:40} {pos}/{len} frames ({per_sec}, {eta} left)")
            .expect("a valid progress template"),
    );
    let started = Instant::now();
    let result = vistr_sim::simulate(config, seed, out, |progress| {
        bar.set_length(progress.frames_total as u64);
        bar.set_position(progress.frames_done as u64);
        bar.set_message(progress.run_id.clone());
    });
    bar.finish_and_clear();
    match result {
        Ok(summary) => {
            println!(
                "wrote {} runs, {} frames to {} in {:.1} s (seed {seed})",
                summary.runs,
                summary.frames,
                summary.root.display(),
                started.elapsed().as_secs_f64()
            );
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("error: simulation into {} failed: {error}", out.display());
            ExitCode::FAILURE
        }
    }
}
