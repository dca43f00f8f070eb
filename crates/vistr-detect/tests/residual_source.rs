//! Where the residual model's estimates come from: cross-fitting, or a
//! hold-out split whose residuals are those of the deployed estimator itself.

mod common;

use vistr_data::Angles;
use vistr_detect::{
    DetectError, DetectorSettings, EstimatorSettings, ResidualSource, SettingsError, StateEstimator, TrainingRun,
};
use vistr_tr::{SyntheticArm, TrSettings};

const JOINTS: usize = 3;

fn runs(count: usize) -> Vec<TrainingRun> {
    let arm = SyntheticArm { height: 32, width: 40, joints: JOINTS, cycle_length: 40, seed: 5 };
    (0..count)
        .map(|k| {
            let (masks, reported) = arm.run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect()
}

fn estimates(estimator: &impl StateEstimator, run: &TrainingRun) -> Angles {
    let mut out = vec![0.0; run.frames() * JOINTS];
    for (mask, row) in run.masks.iter().zip(out.chunks_mut(JOINTS)) {
        estimator.estimate_into(mask, row).unwrap();
    }
    Angles::from_rows(JOINTS, out)
}

#[test]
fn a_hold_out_split_models_the_deployed_estimators_own_errors_on_runs_it_did_not_see() {
    let runs = runs(8);
    let settings = EstimatorSettings::default();
    let fitted =
        settings.fit_for_residuals(&runs, JOINTS, ResidualSource::HoldOut { runs: Some(4) }, &|_, _| {}).unwrap();
    let held: Vec<usize> = (0..8).filter(|&k| fitted.out_of_sample[k].is_some()).collect();
    assert_eq!(held, [1, 3, 5, 7], "held-out runs spread over the fit runs");
    for (k, run) in runs.iter().enumerate() {
        assert_ne!(fitted.out_of_sample[k].is_some(), fitted.in_sample[k].is_some(), "run {k} in exactly one role");
        let own = fitted.out_of_sample[k].as_ref().or(fitted.in_sample[k].as_ref()).unwrap();
        assert_eq!(own, &estimates(&fitted.estimator, run), "run {k}: estimates of the deployed estimator");
    }
    // The deployed estimator is the one fitted on the other runs alone.
    let train: Vec<usize> = vec![0, 2, 4, 6];
    let masks: Vec<_> = train.iter().flat_map(|&k| runs[k].masks.iter().cloned()).collect();
    let angles = Angles::from_frames(JOINTS, train.iter().flat_map(|&k| runs[k].reported.rows()));
    let alone = TrSettings::default().check().unwrap().fit(&masks, &angles).unwrap();
    let by_hand = alone.predict_batch(&runs[1].masks).unwrap();
    let deployed = fitted.out_of_sample[1].as_ref().unwrap();
    let gap = by_hand.as_slice().iter().zip(deployed.as_slice()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(gap < 1e-9, "deployed estimator differs from a fit on the training runs by {gap}");
}

#[test]
fn cross_fitting_estimates_every_run_by_a_model_that_left_it_out() {
    let runs = runs(6);
    let fitted = EstimatorSettings::default()
        .fit_for_residuals(&runs, JOINTS, ResidualSource::CrossFit { folds: Some(3) }, &|_, _| {})
        .unwrap();
    for (k, run) in runs.iter().enumerate() {
        let out = fitted.out_of_sample[k].as_ref().expect("every run has out-of-fold estimates");
        let inside = fitted.in_sample[k].as_ref().expect("and in-sample ones");
        assert_eq!(inside, &estimates(&fitted.estimator, run));
        assert_ne!(out, inside, "run {k}: the fold model is not the deployed one");
    }
}

#[test]
fn hold_out_counts_that_leave_too_little_are_refused_by_name() {
    let runs = runs(6);
    for held in [2, 6] {
        let error = EstimatorSettings::default()
            .fit_for_residuals(&runs, JOINTS, ResidualSource::HoldOut { runs: Some(held) }, &|_, _| {})
            .unwrap_err();
        assert!(
            matches!(error, DetectError::Settings(SettingsError::OutOfRange { name: "residual_source.runs", value, .. }) if value as usize == held),
            "{held} held-out runs: {error}"
        );
    }
}

#[test]
fn a_detector_fitted_on_a_hold_out_split_says_so() {
    let runs = runs(8);
    let info = common::synthetic_cell(32, 40);
    let settings = DetectorSettings {
        residual_source: Some(ResidualSource::HoldOut { runs: None }),
        alpha: 0.02,
        ..DetectorSettings::paper()
    };
    let detector = settings.fit(info, &runs, &|_, _, _| {}).unwrap();
    let summary = &detector.parts().summary;
    assert_eq!(summary.residual_source, "hold-out: estimator fitted on 4 runs, residuals from the other 4");
    assert_eq!(summary.fit_runs.len(), 8);
}
