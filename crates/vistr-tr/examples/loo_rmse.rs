//! Joint-angle accuracy of the tensor regression, out of sample
//! (leave one fit run out) and in sample, per joint and averaged, in degrees.
//!
//! ```text
//! cargo run --release -p vistr-tr --example loo_rmse -- <dataset-dir>
//! cargo run --release -p vistr-tr --example loo_rmse -- --synthetic
//! ```
//!
//! On a dataset directory (the vistr dataset format) it uses the nominal runs
//! of the fit split and their reported angles. `--synthetic` uses 10 runs of
//! the synthetic capsule arm at paper scale instead. Both model forms are
//! evaluated: with a fitted intercept (the default) and the paper's exact form.
//! Options: `--energy <share>` (default 0.95).

use std::process::ExitCode;

use vistr_data::{Angles, Dataset, Mask};
use vistr_tr::{GramAccumulator, Intercept, MaskBasis, ModeRank, SyntheticArm, TrSettings, project_all};

struct RunData {
    id: String,
    masks: Vec<Mask>,
    /// Frames x J, radians.
    angles: Angles,
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut energy = 0.95;
    let mut source = None;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--energy" => {
                i += 1;
                energy = args.get(i).and_then(|v| v.parse().ok()).ok_or("--energy needs a number in (0, 1]")?;
            }
            other => source = Some(other.to_string()),
        }
        i += 1;
    }
    let source = source.ok_or("usage: loo_rmse <dataset-dir> | --synthetic [--energy 0.95]")?;
    let (joint_names, runs) = if source == "--synthetic" { synthetic() } else { load(&source)? };
    if runs.len() < 2 {
        return Err(format!("leave-one-run-out needs at least 2 fit runs, found {}", runs.len()));
    }
    let joints = joint_names.len();
    println!(
        "{} runs, {} frames, {} x {} masks, {} joints, energy share {energy}",
        runs.len(),
        runs.iter().map(|r| r.masks.len()).sum::<usize>(),
        runs[0].masks[0].height(),
        runs[0].masks[0].width(),
        joints
    );
    // Gram matrices are additive, so each fold merges the per-run sums.
    let (h, w) = (runs[0].masks[0].height(), runs[0].masks[0].width());
    let grams: Vec<GramAccumulator> = runs
        .iter()
        .map(|r| GramAccumulator::from_masks(h, w, &r.masks))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    for intercept in [Intercept::Fitted, Intercept::None] {
        let settings = TrSettings {
            rank_h: ModeRank::Energy(energy),
            rank_w: ModeRank::Energy(energy),
            intercept,
            ..TrSettings::default()
        };
        let mut folds = Vec::new();
        for left_out in 0..runs.len() {
            let train: Vec<usize> = (0..runs.len()).filter(|&k| k != left_out).collect();
            let stats = fit_and_score(&settings, &runs, &grams, &train, &[left_out], joints)?;
            folds.push(stats);
        }
        let all: Vec<usize> = (0..runs.len()).collect();
        let in_sample = fit_and_score(&settings, &runs, &grams, &all, &all, joints)?;
        let out_rmse = mean_over(&folds, |s| &s.rmse);
        let out_mae = mean_over(&folds, |s| &s.mae);
        println!("\n## intercept: {intercept:?} (P = {}, Q = {})\n", in_sample.p, in_sample.q);
        println!("| joint | RMSE out (deg) | MAE out (deg) | RMSE in (deg) | MAE in (deg) |");
        println!("|---|---|---|---|---|");
        for (j, name) in joint_names.iter().enumerate() {
            println!(
                "| {name} | {:.3} | {:.3} | {:.3} | {:.3} |",
                out_rmse[j], out_mae[j], in_sample.rmse[j], in_sample.mae[j]
            );
        }
        let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        println!(
            "| average | {:.3} | {:.3} | {:.3} | {:.3} |",
            avg(&out_rmse),
            avg(&out_mae),
            avg(&in_sample.rmse),
            avg(&in_sample.mae)
        );
        for (k, fold) in folds.iter().enumerate() {
            println!(
                "fold {k} (left out {}): average RMSE {:.3} deg, ALS {} sweeps{}",
                runs[k].id,
                avg(&fold.rmse),
                fold.iterations,
                if fold.converged { "" } else { " (not converged)" }
            );
        }
    }
    Ok(())
}

struct Scores {
    rmse: Vec<f64>,
    mae: Vec<f64>,
    p: usize,
    q: usize,
    iterations: usize,
    converged: bool,
}

fn mean_over(folds: &[Scores], field: impl Fn(&Scores) -> &Vec<f64>) -> Vec<f64> {
    let joints = field(&folds[0]).len();
    (0..joints).map(|j| folds.iter().map(|f| field(f)[j]).sum::<f64>() / folds.len() as f64).collect()
}

fn fit_and_score(
    settings: &TrSettings,
    runs: &[RunData],
    grams: &[GramAccumulator],
    train: &[usize],
    test: &[usize],
    joints: usize,
) -> Result<Scores, String> {
    let mut total = grams[train[0]].clone();
    for &k in &train[1..] {
        total.merge(&grams[k]);
    }
    let basis = MaskBasis::from_grams(&total.finish(), settings.rank_h, settings.rank_w).map_err(|e| e.to_string())?;
    let mut frames = Vec::new();
    let mut angles = Angles::from_rows(joints, Vec::new());
    for &k in train {
        frames.extend(project_all(&basis, &runs[k].masks).map_err(|e| e.to_string())?);
        angles.append(&runs[k].angles);
    }
    let (p, q) = (basis.rank_h(), basis.rank_w());
    let model = settings
        .check()
        .and_then(|checked| checked.fit_projected(basis, frames, &angles))
        .map_err(|e| e.to_string())?;
    let mut sq = vec![0.0; joints];
    let mut abs = vec![0.0; joints];
    let mut count = 0usize;
    for &k in test {
        let predicted = model.predict_batch(&runs[k].masks).map_err(|e| e.to_string())?;
        for (pred, truth) in predicted.rows().zip(runs[k].angles.rows()) {
            for j in 0..joints {
                let e = (pred[j] - truth[j]).to_degrees();
                sq[j] += e * e;
                abs[j] += e.abs();
            }
            count += 1;
        }
    }
    let n = count as f64;
    Ok(Scores {
        rmse: sq.iter().map(|s| (s / n).sqrt()).collect(),
        mae: abs.iter().map(|a| a / n).collect(),
        p,
        q,
        iterations: model.report().iterations,
        converged: model.report().converged,
    })
}

fn synthetic() -> (Vec<String>, Vec<RunData>) {
    let arm = SyntheticArm::paper_scale();
    let runs = (0..10)
        .map(|k| {
            let (masks, angles) = arm.run(k);
            RunData { id: format!("synthetic-{k}"), masks, angles }
        })
        .collect();
    ((1..=arm.joints).map(|j| format!("joint{j}")).collect(), runs)
}

fn load(root: &str) -> Result<(Vec<String>, Vec<RunData>), String> {
    let dataset = Dataset::open(root).map_err(|e| e.to_string())?;
    let mut runs = Vec::new();
    for run in dataset.fit_runs() {
        let masks = run.load_masks().map_err(|e| e.to_string())?;
        let angles = run.reported().clone();
        runs.push(RunData { id: run.id().to_string(), masks, angles });
    }
    Ok((dataset.info().joints.clone(), runs))
}
