//! Model files: a round trip and refusal of foreign files.

use vistr_tr::{SyntheticArm, TensorRegression, TrError, TrSettings};

#[test]
fn a_saved_model_loads_back_and_predicts_the_same() {
    let arm = SyntheticArm { height: 30, width: 70, joints: 2, cycle_length: 80, seed: 3 };
    let (masks, angles) = arm.run(0);
    let model = TrSettings::default().fit(&masks, &angles, 2).unwrap();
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
