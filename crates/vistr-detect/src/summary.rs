//! What a fit did and measured, kept in the model file beside the fitted parts.

use serde::{Deserialize, Serialize};

/// What the fit did and measured, kept in the model file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// The fit runs' ids.
    pub fit_runs: Vec<String>,
    /// Their frames.
    pub frames: usize,
    /// The residual model's grid `T` (the shortest run).
    pub grid_frames: usize,
    /// The estimator, in words.
    pub estimator: String,
    /// The residual model, in words.
    pub residuals: String,
    /// How the residual model's estimates were obtained, in words.
    #[serde(default)]
    pub residual_source: String,
    /// Per joint, RMSE of the out-of-sample estimates (the ones the residual
    /// model is fitted on), degrees.
    pub out_of_fold_rmse_deg: Vec<f64>,
    /// Per joint, MAE of the out-of-sample estimates, degrees.
    pub out_of_fold_mae_deg: Vec<f64>,
    /// Per joint, RMSE of the deployed estimator on its own training runs (in sample), degrees.
    pub in_sample_rmse_deg: Vec<f64>,
    /// Per joint, MAE in sample, degrees.
    pub in_sample_mae_deg: Vec<f64>,
    /// `Σ` of the residual model, in degrees².
    pub sigma_deg2: Vec<Vec<f64>>,
    /// Seconds spent: estimator cross-fit, residual model, calibration.
    pub seconds: [f64; 3],
}

/// Per-joint RMSE and MAE in degrees of estimates (per run, radians, paired
/// with the run) against the runs' reported angles; empty for no runs.
pub fn estimate_errors_deg(runs: &[(&crate::TrainingRun, &vistr_data::Angles)]) -> (Vec<f64>, Vec<f64>) {
    let j = runs.first().map_or(0, |(run, _)| run.reported.joints());
    let (mut sq, mut abs, mut count) = (vec![0.0; j], vec![0.0; j], 0usize);
    for (run, estimate) in runs {
        for (k, (a, e)) in run.reported.as_slice().iter().zip(estimate.as_slice()).enumerate() {
            let d = (a - e).to_degrees();
            sq[k % j] += d * d;
            abs[k % j] += d.abs();
        }
        count += run.frames();
    }
    let n = count.max(1) as f64;
    (sq.iter().map(|s| (s / n).sqrt()).collect(), abs.iter().map(|a| a / n).collect())
}
