//! The image-space channel: it sees an arm that moves off its nominal path
//! while the controller reports nominal angles (a replay), stays quiet on
//! nominal cycles, survives a save and load, and needs the phase-indexed model.
//! And the mask clean-up: stored with the model and applied before the estimator.

mod common;

use vistr_data::{Mask, MaskCleanup};
use vistr_detect::{
    DetectError, Detector, DetectorSettings, FrameInput, ImageChannelSettings, ResidualSettings, SettingsError,
    TrainingRun,
};
use vistr_tr::SyntheticArm;

const JOINTS: usize = 3;

fn arm() -> SyntheticArm {
    SyntheticArm { height: 48, width: 64, joints: JOINTS, cycle_length: 80, seed: 4 }
}

fn runs() -> Vec<TrainingRun> {
    (0..8)
        .map(|k| {
            let (masks, reported) = arm().run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect()
}

fn settings(image: bool) -> DetectorSettings {
    let residuals = ResidualSettings::phase_with(image.then(ImageChannelSettings::default));
    DetectorSettings { alpha: 0.02, residuals, ..DetectorSettings::default() }
}

/// Per frame of six new cycles streamed back to back: the joint-space
/// statistic's alarm, the image channel's and the fused alarm. The arm's
/// last joint really turns `shift` radians further; the controller reports
/// the nominal angles.
fn replay(detector: &Detector, shift: f64) -> Vec<(bool, bool, bool)> {
    let arm = arm();
    let mut stream = detector.stream();
    let mut out = Vec::new();
    for (c, run) in (20..26).enumerate() {
        for t in 0..arm.cycle_length {
            let reported = arm.angles(run, t);
            let mut executed = reported.clone();
            executed[JOINTS - 1] += shift;
            let mask = arm.render(&executed);
            let time_s = (c * arm.cycle_length + t) as f64 / 30.0;
            let report = stream.push(FrameInput { mask: &mask, reported: &reported, time_s });
            if report.degraded.is_none() {
                let joint = report.statistic.is_some_and(|g| g > report.threshold);
                let image = match (report.image_statistic, report.image_threshold) {
                    (Some(g), Some(limit)) => g > limit,
                    _ => false,
                };
                out.push((joint, image, report.alarm));
            }
        }
    }
    out
}

fn share(frames: &[(bool, bool, bool)], pick: impl Fn(&(bool, bool, bool)) -> bool) -> f64 {
    frames.iter().filter(|f| pick(f)).count() as f64 / frames.len() as f64
}

#[test]
fn the_image_channel_sees_a_replay_and_is_quiet_on_nominal_cycles() {
    let detector = settings(true).fit(common::synthetic_cell(48, 64), &runs(), &|_, _, _| {}).unwrap();
    let channel = detector.parts().image.as_ref().expect("fitted with an image channel");
    // Two channels share alpha.
    assert!((channel.threshold().alpha - 0.01).abs() < 1e-12);
    assert!((detector.threshold().alpha - 0.01).abs() < 1e-12);

    let clean = replay(&detector, 0.0);
    assert!(share(&clean, |f| f.2) < 0.1, "nominal alarm frequency {}", share(&clean, |f| f.2));
    // The synthetic runs differ from each other by a few percent in amplitude
    // and 0.1 rad in phase per joint, which the image channel counts as
    // nominal spread: it needs a large turn of the last joint here.
    let small = share(&replay(&detector, 0.3), |f| f.1);
    let attacked = replay(&detector, 1.2);
    let image = share(&attacked, |f| f.1);
    assert!(image > 0.5 && image > small, "the image channel flags {small} then {image} of the replayed frames");
    // The fused alarm is the union of the two channels.
    assert!(attacked.iter().chain(&clean).all(|&(joint, image, fused)| fused == (joint || image)));
}

#[test]
fn the_image_channel_survives_a_save_and_load() {
    let detector = settings(true).fit(common::synthetic_cell(48, 64), &runs(), &|_, _, _| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.vmodel");
    detector.save(&path).unwrap();
    let loaded = Detector::load(&path).unwrap();
    assert_eq!(replay(&loaded, 0.1), replay(&detector, 0.1));
    assert!(loaded.parts().image.as_ref().unwrap().describe().contains("image channel"));
}

#[test]
fn a_bad_image_channel_setting_is_refused_with_its_value_before_any_data_is_read() {
    // The image channel is a field of the phase-indexed model's settings: with
    // any other residual model it cannot be written at all.
    let image = ImageChannelSettings { energy: 1.5, ..ImageChannelSettings::default() };
    let residuals = ResidualSettings::phase_with(Some(image));
    let settings = DetectorSettings { residuals, ..settings(true) };
    // No run at all: the settings are refused first, before the runs are looked at.
    let fit_stages = std::sync::atomic::AtomicUsize::new(0);
    let refused = settings
        .fit(common::synthetic_cell(48, 64), &[], &|_, _, _| {
            fit_stages.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap_err();
    assert!(
        matches!(refused, DetectError::Settings(SettingsError::OutOfRange { name: "image.energy", value: 1.5, .. })),
        "{refused}"
    );
    assert_eq!(fit_stages.into_inner(), 0, "no fit stage ran");
}

#[test]
fn the_clean_up_is_stored_and_applied_before_the_estimator() {
    let cleanup = MaskCleanup { median_frames: 1, open: true, close: true };
    let detector = DetectorSettings { cleanup, ..settings(false) }
        .fit(common::synthetic_cell(48, 64), &runs(), &|_, _, _| {})
        .unwrap();
    assert_eq!(detector.parts().cleanup, cleanup);
    let (masks, angles) = arm().run(30);
    // A speck far from the arm, and the same frame without it.
    let mut speckled: Mask = masks[10].clone();
    speckled.set(1, 1, true);
    assert!(!masks[10].get(1, 1));
    let estimate = |mask: &Mask| {
        let mut stream = detector.stream();
        stream.push(FrameInput { mask, reported: angles.frame(10), time_s: 0.0 }).estimate.unwrap()
    };
    assert_eq!(estimate(&speckled), estimate(&masks[10].opened().closed()));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.vmodel");
    detector.save(&path).unwrap();
    assert_eq!(Detector::load(&path).unwrap().parts().cleanup, cleanup);
}
