//! `vistr simulate`: write a simulated work-cell dataset (and a preview sheet), or print the
//! configuration it would use.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use vistr_sim::{Preset, SimConfig};

/// Where the simulator's configuration comes from.
pub enum Source {
    /// A named preset.
    Preset(Preset),
    /// A JSON file holding a whole configuration.
    File(PathBuf),
}

impl Source {
    /// The configuration, checked; a file's problems name the file and the field.
    fn config(&self) -> Result<SimConfig> {
        match self {
            Source::Preset(preset) => Ok(SimConfig::preset(*preset)),
            Source::File(path) => Ok(SimConfig::load(path)?),
        }
    }

    fn describe(&self) -> String {
        match self {
            Source::Preset(preset) => format!("preset {preset}"),
            Source::File(path) => format!("configuration {}", path.display()),
        }
    }
}

/// `--print-config`: the configuration as JSON on standard output.
pub fn print_config(source: &Source) -> Result<()> {
    print!("{}", source.config()?.to_json());
    Ok(())
}

/// Runs the command: the dataset at `out`, optionally a preview PNG.
pub fn run(out: &Path, source: &Source, seed: u64, preview: Option<&Path>) -> Result<()> {
    let config = source.config()?;
    if let Some(path) = preview {
        vistr_sim::preview(config.clone(), path)
            .with_context(|| format!("cannot write the preview {}", path.display()))?;
        println!("wrote the preview sheet {}", path.display());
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
    let summary = result.with_context(|| format!("simulation into {} failed", out.display()))?;
    println!(
        "wrote {} runs, {} frames to {} in {:.1} s ({}, seed {seed})",
        summary.runs,
        summary.frames,
        summary.root.display(),
        started.elapsed().as_secs_f64(),
        source.describe()
    );
    Ok(())
}
