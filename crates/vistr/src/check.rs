//! `vistr check`: read a whole dataset, print a summary, list every problem.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use vistr_data::{AttackKind, CacheLocation, DataError, Dataset, OpenOptions, Run, RunKind, Split};

/// Runs the command; an error (exit code 1) when the dataset is not sound,
/// after every problem found is printed.
pub fn run(root: &Path, cache: CacheLocation) -> anyhow::Result<()> {
    let dataset = match Dataset::load(root, &OpenOptions { cache }) {
        Ok(dataset) => dataset,
        Err(errors) => return Err(report_errors(root, &errors)),
    };
    print_summary(&dataset);
    let errors = verify_masks(&dataset);
    if !errors.is_empty() {
        return Err(report_errors(root, &errors));
    }
    println!("ok: no problems found");
    Ok(())
}

/// Prints every problem; the error says how many there were.
fn report_errors(root: &Path, errors: &[DataError]) -> anyhow::Error {
    for error in errors {
        eprintln!("error: {error}");
    }
    let plural = if errors.len() == 1 { "problem" } else { "problems" };
    anyhow::anyhow!("{} {plural} found in {}", errors.len(), root.display())
}

/// Decodes every mask with a progress bar (hidden when stderr is not a terminal).
fn verify_masks(dataset: &Dataset) -> Vec<DataError> {
    let frames: usize = dataset.runs().iter().map(Run::len).sum();
    let bar = ProgressBar::new(frames as u64).with_style(
        ProgressStyle::with_template("reading masks {bar:40} {pos}/{len} frames ({per_sec}, {eta} left)")
            .expect("a valid progress template"),
    );
    let errors = dataset.verify_masks_with(|| bar.inc(1));
    bar.finish_and_clear();
    errors
}

fn print_summary(dataset: &Dataset) {
    let info = dataset.info();
    let runs = dataset.runs();
    let frames: usize = runs.iter().map(Run::len).sum();
    let count = |f: &dyn Fn(&Run) -> bool| runs.iter().filter(|r| f(r)).count();
    let fit = count(&|r| r.info().kind == RunKind::Nominal { split: Split::Fit });
    let holdout = count(&|r| r.info().kind == RunKind::Nominal { split: Split::Holdout });
    let replay = count(&|r| r.info().attack().is_some_and(|a| a.kind == AttackKind::Replay));
    let injection = count(&|r| r.info().attack().is_some_and(|a| a.kind == AttackKind::Injection));
    let other = count(&|r| r.info().attack().is_some()) - replay - injection;

    println!("dataset {}", dataset.root().display());
    println!("  robot       {}", info.robot);
    println!(
        "  joints      {}: {} (angles in {} on disk)",
        info.joint_count(),
        info.joints.join(", "),
        info.angle_unit.as_str()
    );
    println!("  masks       {} x {} pixels (height x width)", info.height, info.width);
    if let Some(ids) = &info.object_ids {
        println!("  object ids  {ids} (the mask labels that are the robot)");
    }
    println!(
        "  timing      {} fps; nominal cycle {} frames ({:.2} s)",
        info.fps,
        info.cycle_length,
        info.cycle_length as f64 / info.fps
    );
    let mut attack_kinds = format!("{replay} replay, {injection} injection");
    if other > 0 {
        attack_kinds.push_str(&format!(", {other} other"));
    }
    println!(
        "  runs        {}: {fit} nominal fit, {holdout} nominal holdout, {} attack ({attack_kinds})",
        runs.len(),
        replay + injection + other
    );
    println!("  frames      {frames} ({:.1} s)", frames as f64 / info.fps);
    println!();
    println!("  {:<24} {:<8} {:<34} {:>6} {:>7}", "run", "kind", "split / attack", "cycles", "frames");
    for run in runs {
        let (kind, detail) = match &run.info().kind {
            RunKind::Nominal { split } => ("nominal", split.as_str().to_string()),
            RunKind::Attack(attack) => {
                let severity = attack.severity_cm.map(|s| format!(" {s} cm")).unwrap_or_default();
                ("attack", format!("{}{severity} from frame {}", attack.kind.as_str(), attack.onset_frame))
            }
        };
        let truth = if run.truth().is_some() { " +truth" } else { "" };
        println!("  {:<24} {:<8} {:<34} {:>6} {:>7}{truth}", run.id(), kind, detail, run.info().cycles, run.len());
    }
}
