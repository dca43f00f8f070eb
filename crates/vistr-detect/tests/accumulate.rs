//! The MEWMA detector: it keeps its setting across a save and load, and at
//! the same calibrated per-frame false-alarm rate it sees a small persistent
//! falsification far more often than the per-frame test on the same residual
//! model.

mod common;

use vistr_detect::{
    Accumulation, DetectError, Detector, DetectorSettings, DetectorStream, ModelInfo, ResidualSettings, TrainingRun,
};
use vistr_gp::{MeanUncertainty, MvgpSettings, Window};
use vistr_tr::SyntheticArm;

const JOINTS: usize = 3;

fn arm() -> SyntheticArm {
    SyntheticArm { height: 48, width: 64, joints: JOINTS, cycle_length: 80, seed: 4 }
}

fn info() -> ModelInfo {
    common::synthetic_cell(48, 64)
}

fn detector(accumulation: Accumulation, window: Window) -> Detector {
    let runs: Vec<TrainingRun> = (0..8)
        .map(|k| {
            let (masks, reported) = arm().run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect();
    let residuals =
        ResidualSettings::Mvgp { fit: MvgpSettings::default(), window, mean_uncertainty: MeanUncertainty::Include };
    let settings = DetectorSettings { accumulation, residuals, alpha: 0.02, ..DetectorSettings::paper() };
    settings.fit(info(), &runs, &|_, _, _| {}).expect("the detector fits")
}

#[test]
fn mewma_sees_a_small_persistent_shift_that_the_per_frame_test_misses() {
    let per_frame = detector(Accumulation::PerFrame, Window::All);
    let mewma = detector(Accumulation::Mewma { lambda: 0.1 }, Window::All);
    // Twice joint 0's residual scale: the one-step predictive follows much of
    // a persistent shift, so the innovations carry a fraction of it.
    let sd = per_frame.parts().summary.sigma_deg2[0][0].sqrt().to_radians();
    let shift = 2.0 * sd;
    let (clean_frame, clean_mewma) =
        (common::alarm_frequency(&per_frame, &arm(), 0.0), common::alarm_frequency(&mewma, &arm(), 0.0));
    let (hit_frame, hit_mewma) =
        (common::alarm_frequency(&per_frame, &arm(), shift), common::alarm_frequency(&mewma, &arm(), shift));
    assert!(clean_frame < 0.1 && clean_mewma < 0.1, "clean: {clean_frame}, {clean_mewma}");
    assert!(hit_mewma > 0.3 && hit_mewma > 3.0 * hit_frame, "shifted: per frame {hit_frame}, MEWMA {hit_mewma}");
}

#[test]
fn the_accumulation_survives_a_save_and_load() {
    let mewma = detector(Accumulation::Mewma { lambda: 0.1 }, Window::All);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.vmodel");
    mewma.save(&path).unwrap();
    let loaded = Detector::load(&path).unwrap();
    assert_eq!(loaded.parts().accumulation, Accumulation::Mewma { lambda: 0.1 });
    let per_frame = detector(Accumulation::PerFrame, Window::All);
    let refused = DetectorStream::resume(&loaded, &per_frame.stream().checkpoint().unwrap()).unwrap_err();
    assert!(matches!(refused, DetectError::CheckpointOfAnotherModel { .. }), "{refused}");
}

#[test]
fn a_lambda_outside_the_unit_interval_is_refused_by_name() {
    let runs: Vec<TrainingRun> = (0..4)
        .map(|k| {
            let (masks, reported) = arm().run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect();
    let settings = DetectorSettings { accumulation: Accumulation::Mewma { lambda: 0.0 }, ..DetectorSettings::paper() };
    let error = settings.fit(info(), &runs, &|_, _, _| {}).unwrap_err();
    assert!(error.to_string().contains("accumulation"), "{error}");
}
