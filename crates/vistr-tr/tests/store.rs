//! Model files: a round trip and refusal of foreign files.

use vistr_data::StoredMatrix;
use vistr_tr::{FitReport, Intercept, MODEL_KIND, MODEL_VERSION, SyntheticArm, TensorRegression, TrError, TrSettings};

#[test]
fn a_saved_model_loads_back_and_predicts_the_same() {
    let arm = SyntheticArm { height: 30, width: 70, joints: 2, cycle_length: 80, seed: 3 };
    let (masks, angles) = arm.run(0);
    let model = TrSettings::default().check().unwrap().fit(&masks, &angles).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tr.model");
    model.save(&path).unwrap();
    let loaded = TensorRegression::load(&path).unwrap();
    assert_eq!(loaded.report(), model.report());
    assert_eq!(loaded.b_w(), model.b_w());
    assert_eq!(loaded.c_w(), model.c_w());
    assert_eq!(loaded.intercept_kind(), model.intercept_kind());
    assert_eq!(loaded.predict_batch(&masks).unwrap(), model.predict_batch(&masks).unwrap());

    vistr_data::model_file::save(&path, "vistr-gp/mvgp", 1, &0u32).unwrap();
    let err = TensorRegression::load(&path).unwrap_err();
    assert!(matches!(err, TrError::Data(_)), "{err}");
    assert!(err.to_string().contains("vistr-gp/mvgp"), "{err}");
}

/// A model file mirroring the version 2 payload field by field, to corrupt it.
#[derive(serde::Serialize, serde::Deserialize)]
struct Payload {
    height: usize,
    width: usize,
    terms: usize,
    b_h: StoredMatrix,
    b_w: StoredMatrix,
    intercept: Vec<f64>,
    intercept_kind: Intercept,
    c_h: StoredMatrix,
    c_w: StoredMatrix,
    report: FitReport,
}

#[test]
fn a_two_term_model_loads_back_and_a_wrong_term_count_is_refused() {
    let arm = SyntheticArm { height: 30, width: 70, joints: 2, cycle_length: 80, seed: 3 };
    let (masks, angles) = arm.run(0);
    let model = TrSettings { terms: 2, ..TrSettings::default() }.check().unwrap().fit(&masks, &angles).unwrap();
    assert_eq!(model.terms(), 2);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tr2.model");
    model.save(&path).unwrap();
    assert_eq!(vistr_data::model_file::peek(&path).unwrap(), (MODEL_KIND.to_string(), MODEL_VERSION));
    let loaded = TensorRegression::load(&path).unwrap();
    assert_eq!(loaded.terms(), 2);
    assert_eq!(loaded.report(), model.report());
    for r in 0..2 {
        assert_eq!(loaded.b_w_term(r), model.b_w_term(r));
        assert_eq!(loaded.b_h_term(r), model.b_h_term(r));
    }
    assert_eq!(loaded.c_w(), model.c_w());
    assert_eq!(loaded.predict_batch(&masks).unwrap(), model.predict_batch(&masks).unwrap());

    let mut payload: Payload = vistr_data::model_file::load(&path, MODEL_KIND, MODEL_VERSION).unwrap();
    payload.terms = 3;
    vistr_data::model_file::save(&path, MODEL_KIND, MODEL_VERSION, &payload).unwrap();
    let err = TensorRegression::load(&path).unwrap_err().to_string();
    assert!(err.ends_with("3 bilinear terms, but the fit report says 2"), "{err}");
    payload.report.terms = 3;
    vistr_data::model_file::save(&path, MODEL_KIND, MODEL_VERSION, &payload).unwrap();
    let err = TensorRegression::load(&path).unwrap_err();
    assert!(matches!(err, TrError::CorruptModel { .. }), "{err}");
    assert!(err.to_string().ends_with("B_h is 4 x 30, expected R J x H = 3 * 2 x 30 (R = 3, J = 2 from b)"), "{err}");
}

/// `tests/data/tr-v1.model` was written by the one-term code (payload version
/// 1, before issue 9) from this arm with `TrSettings::default()`: it loads as
/// R = 1, and today's R = 1 fit reproduces it to rounding.
#[test]
fn a_version_1_file_loads_as_one_term_and_matches_todays_fit() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tr-v1.model");
    assert_eq!(vistr_data::model_file::peek(&path).unwrap(), (MODEL_KIND.to_string(), 1));
    let old = TensorRegression::load(&path).unwrap();
    assert_eq!((old.terms(), old.report().terms), (1, 1));
    let arm = SyntheticArm { height: 30, width: 70, joints: 2, cycle_length: 80, seed: 3 };
    let (masks, angles) = arm.run(0);
    let new = TrSettings::default().check().unwrap().fit(&masks, &angles).unwrap();
    assert_eq!(new.report().iterations, old.report().iterations);
    assert_eq!((new.report().rank_h, new.report().rank_w), (old.report().rank_h, old.report().rank_w));
    for (a, b) in new.b_w().iter().zip(old.b_w()) {
        assert!((a - b).abs() < 1e-9, "B_w {a} vs {b}");
    }
    let (a, b) = (new.predict_batch(&masks).unwrap(), old.predict_batch(&masks).unwrap());
    let scale = b.as_slice().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (x, y) in a.as_slice().iter().zip(b.as_slice()) {
        assert!((x - y).abs() < 1e-9 * scale, "prediction {x} vs {y}");
    }
}
