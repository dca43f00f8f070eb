//! A stream checkpointed at any frame and resumed, in this process or from a file on a
//! reloaded model, continues exactly as the stream that was never interrupted; a damaged
//! checkpoint, or one resumed on another model, is refused.

mod common;

use vistr_data::{Angles, Mask};
use vistr_detect::{
    Degradation, DetectError, Detector, DetectorSettings, DetectorStream, FrameInput, FrameReport, ThresholdRule,
    TrainingRun,
};
use vistr_tr::SyntheticArm;

const JOINTS: usize = 3;
const FPS: f64 = 30.0;
/// The fixture's degraded frame (an empty mask: the tracker lost the robot).
const EMPTY_FRAME: usize = 47;
/// The frame after which two frames are lost (its successor's timestamp jumps).
const GAP_AFTER: usize = 150;

fn arm() -> SyntheticArm {
    SyntheticArm { height: 48, width: 64, joints: JOINTS, cycle_length: 60, seed: 11 }
}

/// Fitted on six nominal cycles whose holds differ. The threshold is calibrated, not
/// bootstrapped, to keep the test quick: the stream's state does not depend on it.
fn fitted(settings: DetectorSettings) -> Detector {
    let runs: Vec<TrainingRun> = [2, 3, 1, 2, 4, 2]
        .iter()
        .enumerate()
        .map(|(k, &hold)| {
            let (masks, reported) = common::held_cycle(&arm(), k, hold);
            TrainingRun { id: format!("nominal-{k}"), masks, reported: Angles::from_rows(JOINTS, reported) }
        })
        .collect();
    let settings = DetectorSettings { alpha: 0.02, threshold: ThresholdRule::Calibrated.into(), ..settings };
    settings.fit(common::synthetic_cell(48, 64), &runs, &|_, _, _| {}).expect("the detector fits")
}

/// Four unseen cycles back to back, with holds of 2 to 9 frames, one empty mask and two
/// lost frames.
struct Fixture {
    masks: Vec<Mask>,
    angles: Vec<f64>,
}

impl Fixture {
    fn new() -> Self {
        let (mut masks, mut angles) = (Vec::new(), Vec::new());
        for (k, hold) in [2, 9, 0, 5].into_iter().enumerate() {
            let (m, a) = common::held_cycle(&arm(), 30 + k, hold);
            masks.extend(m);
            angles.extend(a);
        }
        masks[EMPTY_FRAME] = Mask::new(48, 64);
        Self { masks, angles }
    }

    fn len(&self) -> usize {
        self.masks.len()
    }

    fn input(&self, t: usize) -> FrameInput<'_> {
        let slot = if t > GAP_AFTER { t + 2 } else { t };
        FrameInput {
            mask: &self.masks[t],
            reported: &self.angles[t * JOINTS..(t + 1) * JOINTS],
            time_s: 100.0 + slot as f64 / FPS,
        }
    }
}

/// Checks that the fixture holds what the test is about, on the uninterrupted reports.
fn check_coverage(reports: &[FrameReport]) {
    assert!(matches!(reports[EMPTY_FRAME].degraded, Some(Degradation::EmptyMask)));
    assert!(matches!(reports[GAP_AFTER + 1].degraded, Some(Degradation::TimestampGap { missing: 2 })));
    let cycles = reports.last().unwrap().cycle;
    assert!(cycles >= 2, "the fixture wraps into a new cycle at least twice, got {cycles}");
    // Within a cycle the phase moves one frame a frame, except where the arm holds (the
    // phase from vision stays), or a boundary or the phase is corrected.
    let irregular = reports
        .windows(2)
        .filter(|w| w[0].cycle == w[1].cycle && w[1].frame == w[0].frame + 1 && w[1].phase != w[0].phase + 1)
        .count();
    assert!(irregular > 0, "the fixture holds or corrects the phase somewhere");
}

/// Every frame after a checkpoint taken at every frame, resumed in this process, equals the
/// uninterrupted stream's report. Halfway, the checkpoint also goes through a file and a
/// model reloaded from its own file.
fn resumes_exactly_at_every_frame(detector: &Detector) {
    let fixture = Fixture::new();
    let mut whole = detector.stream();
    let expected: Vec<FrameReport> = (0..fixture.len()).map(|t| whole.push(fixture.input(t))).collect();
    check_coverage(&expected);

    let folder = tempfile::tempdir().unwrap();
    let (model_path, checkpoint_path) = (folder.path().join("m.vmodel"), folder.path().join("stream.vckpt"));
    detector.save(&model_path).unwrap();
    let reloaded = Detector::load(&model_path).unwrap();
    let mut live = detector.stream();
    for k in 0..fixture.len() {
        let bytes = live.checkpoint().unwrap();
        let mut resumed = if k == fixture.len() / 2 {
            live.save_checkpoint(&checkpoint_path).unwrap();
            DetectorStream::load_checkpoint(&reloaded, &checkpoint_path).unwrap()
        } else {
            DetectorStream::resume(detector, &bytes).unwrap()
        };
        assert_eq!(resumed.frames(), live.frames());
        for (t, report) in expected.iter().enumerate().skip(k) {
            assert_same(&resumed.push(fixture.input(t)), report, k);
        }
        assert_same(&live.push(fixture.input(k)), &expected[k], k);
    }
}

/// Equal to `1e-12` in every number (they are in fact bit for bit the same) and exactly
/// in everything else.
fn assert_same(got: &FrameReport, want: &FrameReport, checkpoint: usize) {
    let close = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    let vectors = |a: &Option<Vec<f64>>, b: &Option<Vec<f64>>| match (a, b) {
        (Some(a), Some(b)) => a.len() == b.len() && a.iter().zip(b).all(|(x, y)| close(*x, *y)),
        (None, None) => true,
        _ => false,
    };
    let scalars = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => close(a, b),
        (None, None) => true,
        _ => false,
    };
    let same = got.frame == want.frame
        && got.cycle == want.cycle
        && got.phase == want.phase
        && got.alarm == want.alarm
        && got.degraded == want.degraded
        && got.camera_shift == want.camera_shift
        && got.vision_lost == want.vision_lost
        && close(got.threshold, want.threshold)
        && vectors(&got.estimate, &want.estimate)
        && vectors(&got.residual, &want.residual)
        && vectors(&got.predictive_mean, &want.predictive_mean)
        && vectors(&got.predictive_sd, &want.predictive_sd)
        && vectors(&got.contributions, &want.contributions)
        && scalars(got.omega, want.omega)
        && scalars(got.statistic, want.statistic)
        && scalars(got.image_statistic, want.image_statistic)
        && scalars(got.image_threshold, want.image_threshold);
    assert!(same, "resumed at frame {checkpoint}, frame {}:\n{got:?}\nvs\n{want:?}", want.frame);
}

#[test]
fn the_default_detector_resumes_exactly_from_a_checkpoint_at_every_frame() {
    resumes_exactly_at_every_frame(&fitted(DetectorSettings::default()));
}

#[test]
fn the_papers_detector_resumes_exactly_from_a_checkpoint_at_every_frame() {
    resumes_exactly_at_every_frame(&fitted(DetectorSettings::paper()));
}

#[test]
fn a_checkpoint_is_refused_on_another_model_and_when_damaged() {
    let detector = fitted(DetectorSettings::default());
    let fixture = Fixture::new();
    let mut stream = detector.stream();
    for t in 0..80 {
        stream.push(fixture.input(t));
    }
    let bytes = stream.checkpoint().unwrap();

    let other = fitted(DetectorSettings { alpha: 0.01, ..DetectorSettings::default() });
    match DetectorStream::resume(&other, &bytes) {
        Err(DetectError::CheckpointOfAnotherModel { checkpoint, model }) => {
            assert_eq!(checkpoint, detector.fingerprint().unwrap());
            assert_eq!(model, other.fingerprint().unwrap());
        }
        other => panic!("resumed on another model: {:?}", other.map(|s| s.frames())),
    }
    let message = |bytes: &[u8]| refusal(DetectorStream::resume(&detector, bytes));
    let mut damaged = bytes.clone();
    let last = damaged.len() - 1;
    damaged[last] ^= 1;
    assert!(message(&damaged).contains("checksum mismatch"), "{}", message(&damaged));
    assert!(message(&bytes[..bytes.len() / 2]).contains("truncated"), "{}", message(&bytes[..bytes.len() / 2]));
    // A model file is not a checkpoint.
    let folder = tempfile::tempdir().unwrap();
    let path = folder.path().join("m.vmodel");
    detector.save(&path).unwrap();
    let model_bytes = std::fs::read(&path).unwrap();
    let refused = message(&model_bytes);
    assert!(refused.contains("expected \"vistr-detect/stream\""), "{refused}");
    // An intact checkpoint still resumes where the stream was.
    assert_eq!(DetectorStream::resume(&detector, &bytes).unwrap().frames(), 80);
}

/// The message of a resume that must fail.
fn refusal(result: vistr_detect::Result<DetectorStream>) -> String {
    match result {
        Err(e) => e.to_string(),
        Ok(s) => panic!("resumed at frame {}", s.frames()),
    }
}

#[test]
fn a_stream_moves_to_another_thread_and_back() {
    let detector = fitted(DetectorSettings::default());
    let fixture = Fixture::new();
    let mut here = detector.stream();
    let expected: Vec<FrameReport> = (0..fixture.len()).map(|t| here.push(fixture.input(t))).collect();
    // The stream owns its detector: it can go to a thread that outlives this scope's borrows.
    let moved = detector.stream();
    let (mut moved, first) = std::thread::spawn(move || {
        let mut moved = moved;
        let fixture = Fixture::new();
        let reports: Vec<FrameReport> = (0..100).map(|t| moved.push(fixture.input(t))).collect();
        (moved, reports)
    })
    .join()
    .expect("the thread ran");
    let rest: Vec<FrameReport> = (100..fixture.len()).map(|t| moved.push(fixture.input(t))).collect();
    assert_eq!([first, rest].concat(), expected);
}
