//! How much the tensor regression changes under refits (issue 16): fits the
//! K leave-one-fold-out models and the model on all fit runs, as
//! `vistr_detect`'s cross-fitting does, and estimates every fit and holdout
//! frame with each of them.
//!
//! ```text
//! cargo run --release -p vistr-tr --example refit_spread -- <dataset-dir> [options] [--out PREFIX]
//! ```
//!
//! Prints, per model, the ranks P and Q, the ALS sweeps, whether it
//! converged, the final objective, and the RMSE on the holdout runs; then,
//! over the holdout frames, each joint's spread of the K fold models'
//! estimates around their mean and the RMS difference of each fold model
//! from the model on all runs, beside the RMSE of that model (all in degrees).
//!
//! With `--out PREFIX` it writes `PREFIX.est.npy` (models x frames x J,
//! degrees; model K is the one on all runs), `PREFIX.rep.npy` (frames x J,
//! the reported angles, degrees), `PREFIX.rows.csv` (the run and frame of
//! each row) and `PREFIX.v.npy` (frames x P Q, each frame projected on the
//! basis of all fit runs) for analysis in numpy.
//!
//! Options: `--terms R` (3), `--folds K` (one per fit run), `--energy SHARE`
//! (0.95), `--rank P,Q` (fixed ranks instead of the energy rule), `--tol T`,
//! `--max-iter N`, `--ridge L` (`AlsSettings::ridge`), `--fixed-basis`
//! (every fold on the basis of all fit runs, to separate the change of the
//! basis from that of the coefficients), `--no-intercept` (the paper's form,
//! `Intercept::None`), `--leading-start` (`AlsStart::Leading`), and
//! `--coefficient-ridge RHO` (`AlsSettings::coefficient_ridge`).

use std::io::Write;
use std::process::ExitCode;

use vistr_data::{Angles, Dataset, Mask};
use vistr_tr::{AlsStart, GramAccumulator, Intercept, MaskBasis, ModeRank, TensorRegression, TrSettings, project_all};

struct RunData {
    id: String,
    masks: Vec<Mask>,
    /// Frames x J, radians.
    angles: Angles,
}

struct Options {
    data: String,
    settings: TrSettings,
    folds: Option<usize>,
    out: Option<String>,
    /// Fit every fold on the basis of all fit runs (isolates the change of
    /// the basis between folds).
    fixed_basis: bool,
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

fn parse() -> Result<Options, String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut settings = TrSettings { terms: 3, ..TrSettings::default() };
    let (mut data, mut folds, mut out, mut fixed_basis) = (None, None, None, false);
    let mut i = 0;
    while i < args.len() {
        let value = |i: usize| args.get(i + 1).cloned().ok_or(format!("{} needs a value", args[i]));
        let number = |i: usize| value(i)?.parse::<f64>().map_err(|e| format!("{}: {e}", args[i]));
        match args[i].as_str() {
            "--terms" => settings.terms = number(i)? as usize,
            "--folds" => folds = Some(number(i)? as usize),
            "--energy" => {
                settings.rank_h = ModeRank::Energy(number(i)?);
                settings.rank_w = ModeRank::Energy(number(i)?);
            }
            "--rank" => {
                let text = value(i)?;
                let (p, q) = text.split_once(',').ok_or("--rank needs P,Q")?;
                settings.rank_h = ModeRank::Fixed(p.parse().map_err(|e| format!("--rank: {e}"))?);
                settings.rank_w = ModeRank::Fixed(q.parse().map_err(|e| format!("--rank: {e}"))?);
            }
            "--tol" => settings.als.tol = number(i)?,
            "--max-iter" => settings.als.max_iter = number(i)? as usize,
            "--ridge" => settings.als.ridge = number(i)?,
            "--coefficient-ridge" => settings.als.coefficient_ridge = number(i)?,
            "--out" => out = Some(value(i)?),
            "--leading-start" => {
                settings.als.start = AlsStart::Leading;
                i += 1;
                continue;
            }
            "--no-intercept" => {
                settings.intercept = Intercept::None;
                i += 1;
                continue;
            }
            "--fixed-basis" => {
                fixed_basis = true;
                i += 1;
                continue;
            }
            other if !other.starts_with("--") => {
                data = Some(other.to_string());
                i += 1;
                continue;
            }
            other => return Err(format!("unknown option {other}")),
        }
        i += 2;
    }
    let data = data.ok_or("usage: refit_spread <dataset-dir> [--terms R] [--folds K] [--out PREFIX] ...")?;
    Ok(Options { data, settings, folds, out, fixed_basis })
}

fn run() -> Result<(), String> {
    let Options { data, settings, folds, out, fixed_basis } = parse()?;
    let Loaded { joints: joint_names, fit, holdout } = load(&data)?;
    let joints = joint_names.len();
    let folds = folds.unwrap_or(fit.len());
    if !(2..=fit.len()).contains(&folds) {
        return Err(format!("--folds must lie in 2..={}", fit.len()));
    }
    println!("{settings:?}");
    let (h, w) = (fit[0].masks[0].height(), fit[0].masks[0].width());
    let grams: Vec<GramAccumulator> = fit
        .iter()
        .map(|r| GramAccumulator::from_masks(h, w, &r.masks))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    let all: Vec<usize> = (0..fit.len()).collect();
    let full_basis = basis_of(&settings, &grams, &all)?;
    let mut models = Vec::new();
    for fold in 0..=folds {
        // Fold `folds` is the model on all runs (the deployed one).
        let train: Vec<usize> = (0..fit.len()).filter(|k| fold == folds || k % folds != fold).collect();
        let basis = if fixed_basis { full_basis.clone() } else { basis_of(&settings, &grams, &train)? };
        let model = fit_on(&settings, &fit, basis.clone(), &train, joints)?;
        models.push((model, basis));
    }
    let all_runs: Vec<&RunData> = fit.iter().chain(&holdout).collect();
    let estimates: Vec<Vec<f64>> = models
        .iter()
        .map(|(m, _)| {
            let per_run: Result<Vec<Angles>, String> =
                all_runs.iter().map(|r| m.predict_batch(&r.masks).map_err(|e| e.to_string())).collect();
            per_run.map(|v| v.iter().flat_map(Angles::as_slice).map(|a| a.to_degrees()).collect())
        })
        .collect::<Result<_, _>>()?;
    let reported: Vec<f64> = all_runs.iter().flat_map(|r| r.angles.as_slice().iter().map(|a| a.to_degrees())).collect();
    let fit_frames: usize = fit.iter().map(|r| r.masks.len()).sum();
    let rows = reported.len() / joints;

    println!(
        "\n| model | trained on | P | Q | sweeps | converged | objective / frame | holdout RMSE (deg, mean over joints) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (k, (model, _)) in models.iter().enumerate() {
        let report = model.report();
        let label = if k == folds { "all".to_string() } else { format!("fold {k}") };
        let rmse = rmse_per_joint(&estimates[k], &reported, fit_frames..rows, joints);
        println!(
            "| {label} | {} runs | {} | {} | {} | {} | {:.4e} | {:.4} |",
            fit.len() - if k == folds { 0 } else { (0..fit.len()).filter(|i| i % folds == k).count() },
            report.rank_h,
            report.rank_w,
            report.iterations,
            report.converged,
            report.objective.last().copied().unwrap_or(f64::NAN) / report.frames as f64,
            mean(&rmse)
        );
    }

    // Over the holdout frames: the fold models' spread around their mean,
    // and each fold model's RMS difference from the model on all runs.
    let holdout_rows = fit_frames..rows;
    let mut spread = vec![0.0; joints];
    let mut from_full = vec![0.0; joints];
    for t in holdout_rows.clone() {
        for j in 0..joints {
            let values: Vec<f64> = (0..folds).map(|k| estimates[k][t * joints + j]).collect();
            let centre = mean(&values);
            spread[j] += values.iter().map(|v| (v - centre).powi(2)).sum::<f64>() / (folds - 1) as f64;
            let full = estimates[folds][t * joints + j];
            from_full[j] += values.iter().map(|v| (v - full).powi(2)).sum::<f64>() / folds as f64;
        }
    }
    let n = holdout_rows.len() as f64;
    let full_rmse = rmse_per_joint(&estimates[folds], &reported, holdout_rows, joints);
    println!("\nholdout frames ({n}), degrees, per joint {}:", joint_names.join(" "));
    println!("  sd of the fold models' estimates     {}", format_row(spread.iter().map(|s| (s / n).sqrt())));
    println!("  RMS fold model - model on all runs   {}", format_row(from_full.iter().map(|s| (s / n).sqrt())));
    println!("  RMSE of the model on all runs        {}", format_row(full_rmse.iter().copied()));

    if let Some(prefix) = out {
        let (_, basis) = &models[folds];
        let pq = basis.rank_h() * basis.rank_w();
        let projected: Vec<f64> = all_runs
            .iter()
            .map(|r| project_all(basis, &r.masks).map_err(|e| e.to_string()))
            .collect::<Result<Vec<_>, _>>()?
            .concat();
        write_npy(&format!("{prefix}.est.npy"), &estimates.concat(), &[models.len(), rows, joints])?;
        write_npy(&format!("{prefix}.rep.npy"), &reported, &[rows, joints])?;
        write_npy(&format!("{prefix}.v.npy"), &projected, &[rows, pq])?;
        let mut csv = String::from("set,run,frame\n");
        for (k, run) in all_runs.iter().enumerate() {
            let set = if k < fit.len() { "fit" } else { "holdout" };
            for frame in 0..run.masks.len() {
                csv.push_str(&format!("{set},{},{frame}\n", run.id));
            }
        }
        std::fs::write(format!("{prefix}.rows.csv"), csv).map_err(|e| e.to_string())?;
        println!("wrote {prefix}.est.npy, .rep.npy, .v.npy, .rows.csv");
    }
    Ok(())
}

/// The basis of the runs `train`, from their merged Gram matrices.
fn basis_of(settings: &TrSettings, grams: &[GramAccumulator], train: &[usize]) -> Result<MaskBasis, String> {
    let mut total = grams[train[0]].clone();
    for &k in &train[1..] {
        total.merge(&grams[k]);
    }
    MaskBasis::from_grams(&total.finish(), settings.rank_h, settings.rank_w).map_err(|e| e.to_string())
}

fn fit_on(
    settings: &TrSettings,
    runs: &[RunData],
    basis: MaskBasis,
    train: &[usize],
    joints: usize,
) -> Result<TensorRegression, String> {
    let mut frames = Vec::new();
    let mut angles = Angles::from_rows(joints, Vec::new());
    for &k in train {
        frames.extend(project_all(&basis, &runs[k].masks).map_err(|e| e.to_string())?);
        angles.append(&runs[k].angles);
    }
    settings.check().and_then(|checked| checked.fit_projected(basis, frames, &angles)).map_err(|e| e.to_string())
}

fn rmse_per_joint(estimates: &[f64], reported: &[f64], rows: std::ops::Range<usize>, joints: usize) -> Vec<f64> {
    let n = rows.len() as f64;
    (0..joints)
        .map(|j| {
            (rows.clone().map(|t| (estimates[t * joints + j] - reported[t * joints + j]).powi(2)).sum::<f64>() / n)
                .sqrt()
        })
        .collect()
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

fn format_row(values: impl Iterator<Item = f64>) -> String {
    values.map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(" ")
}

/// A little-endian f64 `.npy` file (format version 1.0).
fn write_npy(path: &str, data: &[f64], shape: &[usize]) -> Result<(), String> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let shape = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + length (2) + header, padded to 64 bytes, ending in a newline.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut file = std::io::BufWriter::new(std::fs::File::create(path).map_err(|e| format!("{path}: {e}"))?);
    let length = u16::try_from(header.len()).map_err(|_| "npy header too long".to_string())?;
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&length.to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    file.write_all(&bytes).map_err(|e| e.to_string())?;
    for v in data {
        file.write_all(&v.to_le_bytes()).map_err(|e| e.to_string())?;
    }
    file.flush().map_err(|e| e.to_string())
}

/// A dataset's joint names, fit runs and nominal holdout runs.
struct Loaded {
    joints: Vec<String>,
    fit: Vec<RunData>,
    holdout: Vec<RunData>,
}

/// The fit runs and the nominal holdout runs (ids `holdout-*`) of a dataset.
fn load(root: &str) -> Result<Loaded, String> {
    let dataset = Dataset::open(root).map_err(|e| e.to_string())?;
    let read = |run: &vistr_data::Run| -> Result<RunData, String> {
        let masks = run.load_masks().map_err(|e| e.to_string())?;
        Ok(RunData { id: run.id().to_string(), masks, angles: run.reported().clone() })
    };
    let fit = dataset.fit_runs().map(read).collect::<Result<Vec<_>, _>>()?;
    let holdout =
        dataset.runs().iter().filter(|r| r.id().starts_with("holdout")).map(read).collect::<Result<_, _>>()?;
    Ok(Loaded { joints: dataset.info().joints.clone(), fit, holdout })
}
