//! The CNN learns a mask-to-angle map it can learn, deterministically, and
//! survives a save and a load.

use vistr_cnn::{CnnError, CnnModel, CnnSettings};
use vistr_data::{Angles, Mask};

use std::sync::OnceLock;

/// A bar whose length is the "angle"; a second joint is its mirror. (The
/// paper's network ends in a global average pool, so it sees a shape's size
/// far better than its position.)
fn frame(x: usize) -> (Mask, Vec<f64>) {
    (Mask::from_fn(8, 40, |r, c| (2..x + 6).contains(&c) && (1..7).contains(&r)), vec![x as f64, 40.0 - x as f64])
}

fn settings() -> CnnSettings {
    CnnSettings {
        downsample: 1,
        frame_stride: 1,
        max_epochs: 25,
        patience: 25,
        batch_size: 16,
        learning_rate: 1e-2,
        ..Default::default()
    }
}

/// Masks and their angles.
fn frames(positions: impl Iterator<Item = usize>) -> (Vec<Mask>, Angles) {
    let (masks, angles): (Vec<Mask>, Vec<Vec<f64>>) = positions.map(frame).unzip();
    (masks, Angles::from_frames(2, angles.iter().map(Vec::as_slice)))
}

/// Even positions train; odd positions are never seen.
fn training_frames() -> (Vec<Mask>, Angles) {
    frames((0..32).step_by(2).cycle().take(80))
}

/// Trains with `settings` on [`training_frames`].
fn fit(settings: &CnnSettings) -> CnnModel {
    let (masks, angles) = training_frames();
    settings.check().unwrap().fit(masks, &angles, |_| {}).unwrap()
}

/// Candle's CPU convolutions are slow to train: train once per test binary.
fn train() -> &'static CnnModel {
    static MODEL: OnceLock<CnnModel> = OnceLock::new();
    MODEL.get_or_init(|| fit(&settings()))
}

#[test]
fn learns_a_learnable_map_and_generalises_to_unseen_positions() {
    let model = train();
    let history = model.history();
    assert!(history[model.best_epoch()].validation_loss < 0.2 * history[0].validation_loss, "{history:?}");
    let unseen: Vec<usize> = (1..31).step_by(2).collect();
    let masks: Vec<Mask> = unseen.iter().map(|&x| frame(x).0).collect();
    let predictions = model.predict_batch(&masks).unwrap();
    let rmse = (unseen.iter().zip(predictions.rows()).map(|(&x, p)| (p[0] - x as f64).powi(2)).sum::<f64>()
        / unseen.len() as f64)
        .sqrt();
    // The positions span 0..30: a constant guess has an RMSE of about 9.
    assert!(rmse < 3.0, "out-of-sample RMSE {rmse}");
}

#[test]
fn same_seed_same_model() {
    let short = CnnSettings { max_epochs: 2, ..settings() };
    let (a, b) = (fit(&short), fit(&short));
    let mask = frame(7).0;
    assert_eq!(a.predict(&mask).unwrap(), b.predict(&mask).unwrap());
    let other = fit(&CnnSettings { seed: 1, ..short });
    assert_ne!(a.predict(&mask).unwrap(), other.predict(&mask).unwrap());
}

#[test]
fn save_and_load_give_the_same_predictions() {
    let model = train();
    let folder = tempfile::tempdir().unwrap();
    let path = folder.path().join("cnn.model");
    model.save(&path).unwrap();
    let loaded = CnnModel::load(&path).unwrap();
    let mask = frame(11).0;
    assert_eq!(model.predict(&mask).unwrap(), loaded.predict(&mask).unwrap());
    assert_eq!(loaded.history(), model.history());

    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let error = CnnModel::load(&path).unwrap_err().to_string();
    assert!(error.contains("truncated"), "{error}");
}

#[test]
fn bad_settings_are_refused_before_any_data_with_their_values() {
    let refused = |settings: CnnSettings| settings.check().unwrap_err();
    let error = refused(CnnSettings { downsample: 0, ..settings() });
    assert!(matches!(error, CnnError::InvalidSetting { name: "downsample", value: 0.0, .. }), "{error}");
    assert_eq!(error.to_string(), "invalid setting `downsample` = 0: must be at least 1");
    let error = refused(CnnSettings { batch_size: 0, ..settings() });
    assert!(matches!(error, CnnError::InvalidSetting { name: "batch_size", .. }), "{error}");
    let error = refused(CnnSettings { learning_rate: -1e-3, ..settings() });
    assert!(matches!(error, CnnError::InvalidSetting { name: "learning_rate", value: -1e-3, .. }), "{error}");
    let error = refused(CnnSettings { validation_share: 1.0, ..settings() });
    assert!(matches!(error, CnnError::InvalidSetting { name: "validation_share", value: 1.0, .. }), "{error}");
    assert_eq!(settings().check().unwrap().settings(), &settings());
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let checked = settings().check().unwrap();
    let (masks, angles) = frames(0..8);
    let mut nan = angles.clone().into_vec();
    nan[7] = f64::NAN;
    let error = checked.fit(masks.clone(), &Angles::from_rows(2, nan), |_| {}).unwrap_err();
    assert!(matches!(&error, CnnError::FrameAngles { frame: 3, joints: 2, angles } if angles[1].is_nan()), "{error}");
    assert!(error.to_string().contains("expected 2 finite angles"), "{error}");
    let error = checked.fit(masks[..7].to_vec(), &angles, |_| {}).unwrap_err();
    assert!(matches!(error, CnnError::FrameCount { masks: 7, frames: 8 }), "{error}");
    assert_eq!(error.to_string(), "invalid training data: 7 masks but 8 frames of angles");
    let error = checked.fit(masks.iter().cloned().chain(masks.clone()), &angles, |_| {}).unwrap_err();
    assert!(matches!(error, CnnError::FrameCount { masks: 16, frames: 8 }), "{error}");
    let mut mixed = masks.clone();
    mixed[5] = Mask::new(8, 41);
    let error = checked.fit(mixed, &angles, |_| {}).unwrap_err();
    assert!(
        matches!(error, CnnError::FrameSize { frame: 5, height: 8, width: 41, first_height: 8, first_width: 40 }),
        "{error}"
    );
    let error = checked.fit(std::iter::empty(), &Angles::from_rows(2, Vec::new()), |_| {}).unwrap_err();
    assert!(matches!(error, CnnError::NoFrames), "{error}");
    assert!(error.to_string().contains("no training frames"), "{error}");
    let (masks, angles) = frames(0..2);
    let error = checked.fit(masks, &angles, |_| {}).unwrap_err();
    assert!(matches!(error, CnnError::TooFewFrames { frames: 2, .. }), "{error}");
    let model = train();
    let error = model.predict(&Mask::new(8, 41)).unwrap_err();
    assert!(matches!(error, CnnError::MaskSize { found_width: 41, .. }), "{error}");
}
