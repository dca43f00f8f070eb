//! The online stream: reproducible across a save/load, honest about bad
//! frames, and pointing at the joint whose data are false.

mod common;

use vistr_data::{Angles, Mask};
use vistr_detect::{
    DetectError, Detector, DetectorSettings, DetectorStream, FrameInput, FrameReport, ModelInfo, PhaseSource,
    ResidualSettings, ThresholdRule, TrainingRun,
};
use vistr_tr::SyntheticArm;

const JOINTS: usize = 3;

fn arm(cycle_length: usize) -> SyntheticArm {
    SyntheticArm { height: 48, width: 64, joints: JOINTS, cycle_length, seed: 11 }
}

fn info() -> ModelInfo {
    common::synthetic_cell(48, 64)
}

/// One cycle of run `run` with its first pose held `hold` frames, then 60 frames of motion.
fn cycle(run: usize, hold: usize) -> (Vec<Mask>, Vec<f64>) {
    common::held_cycle(&arm(60), run, hold)
}

/// Six nominal cycles whose holds differ.
fn detector_with(threshold: ThresholdRule, residuals: ResidualSettings) -> Detector {
    let runs: Vec<TrainingRun> = [2, 3, 1, 2, 4, 2]
        .iter()
        .enumerate()
        .map(|(k, &hold)| {
            let (masks, reported) = cycle(k, hold);
            TrainingRun { id: format!("nominal-{k}"), masks, reported: Angles::from_rows(JOINTS, reported) }
        })
        .collect();
    let settings =
        DetectorSettings { alpha: 0.02, threshold: threshold.into(), residuals, ..DetectorSettings::paper() };
    settings.fit(info(), &runs, &|_, _, _| {}).expect("the detector fits")
}

fn detector(threshold: ThresholdRule) -> Detector {
    detector_with(threshold, ResidualSettings::mvgp())
}

/// Back-to-back cycles of runs the detector has not seen, with these holds.
fn recording(holds: &[usize]) -> (Vec<Mask>, Vec<f64>) {
    let (mut masks, mut angles) = (Vec::new(), Vec::new());
    for (k, &hold) in holds.iter().enumerate() {
        let (m, a) = cycle(20 + k, hold);
        masks.extend(m);
        angles.extend(a);
    }
    (masks, angles)
}

fn input<'a>(masks: &'a [Mask], angles: &'a [f64], t: usize) -> FrameInput<'a> {
    FrameInput { mask: &masks[t], reported: &angles[t * JOINTS..(t + 1) * JOINTS], time_s: t as f64 / 30.0 }
}

#[test]
fn a_stream_cut_into_pieces_across_a_save_and_load_gives_identical_reports() {
    let detector = detector(ThresholdRule::Calibrated);
    let (masks, angles) = recording(&[2, 4, 0, 3]);
    let mut whole = detector.stream();
    let expected: Vec<FrameReport> = (0..masks.len()).map(|t| whole.push(input(&masks, &angles, t))).collect();

    let folder = tempfile::tempdir().unwrap();
    let path = folder.path().join("detector.vmodel");
    let mut got = Vec::new();
    let mut stream = detector.stream();
    for t in 0..97 {
        got.push(stream.push(input(&masks, &angles, t)));
    }
    detector.save(&path).unwrap();
    let reloaded = Detector::load(&path).unwrap();
    let mut stream = DetectorStream::resume(&reloaded, &stream.checkpoint().unwrap()).unwrap();
    for t in 97..150 {
        got.push(stream.push(input(&masks, &angles, t)));
    }
    detector.save(&path).unwrap();
    let again = Detector::load(&path).unwrap();
    let mut stream = DetectorStream::resume(&again, &stream.checkpoint().unwrap()).unwrap();
    for t in 150..masks.len() {
        got.push(stream.push(input(&masks, &angles, t)));
    }
    assert_eq!(got.len(), expected.len());
    for (a, b) in got.iter().zip(&expected) {
        assert_eq!(a, b, "frame {}", b.frame);
    }
    // A fresh stream on the reloaded model is the same stream.
    let mut fresh = again.stream();
    for (t, b) in expected.iter().enumerate() {
        assert_eq!(&fresh.push(input(&masks, &angles, t)), b);
    }
    assert!(expected.iter().all(|r| r.degraded.is_none()), "clean frames are all tested");
}

#[test]
fn a_stream_refuses_to_continue_on_another_model() {
    let a = detector(ThresholdRule::Calibrated);
    let b = detector(ThresholdRule::Chi2);
    let refused = DetectorStream::resume(&b, &a.stream().checkpoint().unwrap()).unwrap_err();
    assert!(matches!(refused, DetectError::CheckpointOfAnotherModel { .. }), "{refused}");
}

#[test]
fn bad_frames_are_reported_as_degraded_and_the_stream_goes_on() {
    let detector = detector(ThresholdRule::Calibrated);
    let (masks, angles) = recording(&[2, 2]);
    let mut stream = detector.stream();
    let empty = Mask::new(48, 64);
    let wrong_size = Mask::new(24, 32);
    let mut tags = Vec::new();
    for t in 0..100 {
        let mut frame = input(&masks, &angles, t);
        let nan = [f64::NAN, 0.0, 0.0];
        match t {
            10 => frame.mask = &empty,
            20 => frame.mask = &wrong_size,
            30 => frame.reported = &nan,
            40 => frame.reported = &angles[..2],
            50 => frame.time_s = f64::NAN,
            60 => frame.time_s = 0.0,
            _ => {}
        }
        if t >= 70 {
            // Three frames lost after frame 69: timestamps jump.
            frame.time_s = (t + 3) as f64 / 30.0;
        }
        let report = stream.push(frame);
        if let Some(reason) = &report.degraded {
            assert!(!report.alarm && report.statistic.is_none(), "frame {t}: {reason}");
            assert!(!reason.to_string().is_empty());
            tags.push((t, reason.tag()));
        } else {
            assert!(report.statistic.is_some_and(f64::is_finite), "frame {t}");
        }
        if t >= 70 {
            assert_eq!(report.frame, t as u64 + 3, "lost frames count in the stream's frame index");
        }
    }
    assert_eq!(
        tags,
        vec![
            (10, "empty_mask"),
            (20, "mask_size"),
            (30, "non_finite_angle"),
            (40, "angle_count"),
            (50, "bad_timestamp"),
            (60, "bad_timestamp"),
            (70, "timestamp_gap"),
        ]
    );
    assert_eq!(stream.frames(), 103);
}

#[test]
fn falsified_angles_raise_alarms_that_point_at_the_joint() {
    let (masks, mut angles) = recording(&[2, 2, 2]);
    let onset = 70;
    for t in onset..masks.len() {
        angles[t * JOINTS + 1] += 0.5;
    }
    for residuals in [ResidualSettings::Iid, ResidualSettings::mvgp()] {
        let detector = detector_with(ThresholdRule::Calibrated, residuals.clone());
        let mut stream = detector.stream();
        let reports: Vec<FrameReport> = (0..masks.len()).map(|t| stream.push(input(&masks, &angles, t))).collect();
        for r in &reports {
            let c: f64 = r.contributions.as_ref().unwrap().iter().sum();
            assert!((c - r.statistic.unwrap()).abs() < 1e-6 * r.statistic.unwrap().max(1.0));
        }
        let onset_report = &reports[onset];
        assert!(onset_report.alarm && onset_report.top_joint() == Some(1), "{residuals:?}: {onset_report:?}");
        if residuals == ResidualSettings::Iid {
            // The i.i.d. predictive does not follow the falsified data.
            let after = &reports[onset..];
            let alarms = after.iter().filter(|r| r.alarm).count();
            assert!(alarms as f64 > 0.9 * after.len() as f64, "{alarms} of {} attacked frames alarm", after.len());
            let pointing = after.iter().filter(|r| r.alarm && r.top_joint() == Some(1)).count();
            assert!(pointing as f64 > 0.9 * alarms as f64, "{pointing} of {alarms} alarms point at joint 1");
        }
    }
}

#[test]
fn cycle_boundaries_come_from_the_camera() {
    let detector = detector(ThresholdRule::Calibrated);
    let holds = [2, 5, 0, 3, 2];
    let (masks, angles) = recording(&holds);
    // The controller's stream is frozen (a replay of one frame): the
    // boundaries must not depend on it.
    let frozen: Vec<f64> = (0..masks.len()).flat_map(|_| angles[..JOINTS].to_vec()).collect();
    let mut stream = detector.stream();
    let reports: Vec<FrameReport> = (0..masks.len()).map(|t| stream.push(input(&masks, &frozen, t))).collect();
    let PhaseSource::FrameCount(cycle) = &detector.parts().phase else { panic!("the MVGP counts frames") };
    let search = cycle.search;
    let mut start = 0;
    for (c, &hold) in holds.iter().enumerate() {
        let n = hold + 60;
        // Once the boundary is decided (the search window has passed), every
        // frame of the cycle carries its true phase, to the synthetic arm's
        // own run-to-run timing variation (a phase shift of up to 2 frames);
        // the holds vary by 5.
        // (Past the nominal length less the search, the next cycle has begun provisionally.)
        let nominal = cycle.nominal_length;
        let (from, to) = (start + search + 1, (start + n).min(start + nominal - search));
        for (t, r) in reports.iter().enumerate().take(to).skip(from) {
            assert_eq!(r.cycle, c as u64, "frame {t}");
            assert!(r.phase.abs_diff((t - start) as u64) <= 2, "frame {t}: phase {} in cycle {c}", r.phase);
        }
        start += n;
    }
}

#[test]
fn a_model_file_of_an_older_version_is_refused_with_the_version_to_refit_with() {
    let detector = detector(ThresholdRule::Calibrated);
    let folder = tempfile::tempdir().unwrap();
    let path = folder.path().join("old.vmodel");
    let older = vistr_detect::MODEL_VERSION - 1;
    vistr_data::model_file::save(&path, vistr_detect::MODEL_KIND, older, detector.parts()).unwrap();
    let refused = Detector::load(&path).unwrap_err();
    assert!(
        matches!(refused, DetectError::ModelVersion { version, reads, .. } if version == older && reads == vistr_detect::MODEL_VERSION),
        "{refused}"
    );
    let message = refused.to_string();
    assert!(message.contains(&format!("reads version {}", vistr_detect::MODEL_VERSION)), "{message}");
    assert!(message.contains("refit it with this build"), "{message}");
}

#[test]
fn a_frame_degraded_before_the_stream_is_not_tested_and_leaves_the_state_as_a_degraded_frame_does() {
    let detector = detector(ThresholdRule::Calibrated);
    let (masks, angles) = recording(&[2, 3]);
    // Frame 30 without a controller reading, against frame 30 with a NaN angle: neither is
    // tested, and the stream goes on identically after both.
    let mut given = detector.stream();
    let mut nan = detector.stream();
    let stale = vistr_detect::Degradation::EncoderStale { before_s: Some(0.05), after_s: None };
    for t in 0..masks.len() {
        let (a, b) = if t == 30 {
            let reported = [f64::NAN, 0.0, 0.0];
            let time_s = t as f64 / 30.0;
            let a = given.push_degraded(&masks[t], time_s, stale.clone());
            let b = nan.push(FrameInput { mask: &masks[t], reported: &reported, time_s });
            assert_eq!(a.degraded.as_ref().map(|d| d.tag()), Some("encoder_stale"));
            assert!(a.statistic.is_none() && !a.alarm);
            assert!(!a.degraded.as_ref().unwrap().is_camera());
            assert_eq!((a.cycle, a.phase, &a.estimate), (b.cycle, b.phase, &b.estimate));
            (a, b)
        } else {
            (given.push(input(&masks, &angles, t)), nan.push(input(&masks, &angles, t)))
        };
        if t != 30 {
            assert_eq!(a, b, "frame {t}");
        }
    }
    // An unreadable image: an empty mask in its place, reported with the decoder's reason.
    let mut stream = detector.stream();
    let unreadable = vistr_detect::Degradation::MaskUnreadable { reason: "truncated PNG".into() };
    let report = stream.push_degraded(&Mask::new(48, 64), 0.0, unreadable);
    assert_eq!(report.degraded.as_ref().map(|d| d.tag()), Some("mask_unreadable"));
    assert!(report.degraded.unwrap().to_string().contains("truncated PNG"));
}

#[test]
fn a_model_with_object_ids_reports_their_absence_and_keeps_them_in_its_file() {
    let (masks, angles) = recording(&[2, 2]);
    let runs: Vec<TrainingRun> = [2, 3, 1, 2, 4, 2]
        .iter()
        .enumerate()
        .map(|(k, &hold)| {
            let (masks, reported) = cycle(k, hold);
            TrainingRun { id: format!("nominal-{k}"), masks, reported: Angles::from_rows(JOINTS, reported) }
        })
        .collect();
    let ids: vistr_data::ObjectIds = "1,3".parse().unwrap();
    let labelled = ModelInfo { object_ids: Some(ids.clone()), ..info() };
    let settings = DetectorSettings { alpha: 0.02, ..DetectorSettings::paper() };
    let detector = settings.fit(labelled, &runs, &|_, _, _| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("labelled.vistr");
    detector.save(&path).unwrap();
    let detector = Detector::load(&path).unwrap();
    assert_eq!(detector.info().object_ids, Some(ids.clone()));

    let empty = Mask::new(48, 64);
    let mut stream = detector.stream();
    for t in 0..20 {
        let mut frame = input(&masks, &angles, t);
        if t == 10 {
            frame.mask = &empty;
        }
        let report = stream.push(frame);
        let expected = (t == 10).then(|| vistr_detect::Degradation::ObjectsAbsent { ids: ids.clone() });
        assert_eq!(report.degraded, expected, "frame {t}");
        if t == 10 {
            let reason = report.degraded.unwrap();
            assert_eq!(reason.tag(), "objects_absent");
            assert!(reason.is_camera());
            assert_eq!(reason.to_string(), "none of the robot's object ids (1,3) is in the mask");
        }
    }
}
