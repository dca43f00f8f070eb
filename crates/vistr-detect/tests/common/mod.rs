//! Shared by the integration tests.

use vistr_data::Mask;
use vistr_detect::{Detector, FrameInput, ModelInfo, TrainingRun};
use vistr_tr::SyntheticArm;

/// A three-joint synthetic cell with masks of `height` x `width`, at 30 fps.
pub fn synthetic_cell(height: usize, width: usize) -> ModelInfo {
    ModelInfo {
        robot: "synthetic".into(),
        joints: vec!["a".into(), "b".into(), "c".into()],
        fps: 30.0,
        height,
        width,
        object_ids: None,
    }
}

/// Runs `0..n` of `arm`, one cycle each, as nominal fit runs.
#[allow(dead_code)] // not every test binary uses it
pub fn nominal_runs(arm: &SyntheticArm, n: usize) -> Vec<TrainingRun> {
    (0..n)
        .map(|k| {
            let (masks, reported) = arm.run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect()
}

/// One cycle of run `run` of `arm`: the arm holds its first pose for `hold` frames (hold
/// times vary from cycle to cycle, as a controller waits on I/O), then moves; the reported
/// angles carry a deterministic encoder noise.
#[allow(dead_code)] // not every test binary uses it
pub fn held_cycle(arm: &SyntheticArm, run: usize, hold: usize) -> (Vec<Mask>, Vec<f64>) {
    let (moving, angles) = arm.run(run);
    let mut masks = vec![moving[0].clone(); hold];
    let mut reported: Vec<f64> = (0..hold).flat_map(|_| angles.frame(0).to_vec()).collect();
    masks.extend(moving);
    reported.extend_from_slice(angles.as_slice());
    let mut state = 0x2545_F491_4F6C_DD1Du64 ^ run as u64;
    for a in &mut reported {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        *a += 2e-3 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
    }
    (masks, reported)
}

/// The alarm frequency over six new cycles of `arm` (runs 20..26), streamed
/// back to back, whose joint 0 is reported `shift` radians off.
#[allow(dead_code)] // not every test binary uses it
pub fn alarm_frequency(detector: &Detector, arm: &SyntheticArm, shift: f64) -> f64 {
    let mut stream = detector.stream();
    let (mut alarms, mut tested) = (0usize, 0usize);
    for (c, run) in (20..26).enumerate() {
        let (masks, angles) = arm.run(run);
        for (t, mask) in masks.iter().enumerate() {
            let mut reported = angles.frame(t).to_vec();
            reported[0] += shift;
            let time_s = (c * masks.len() + t) as f64 / 30.0;
            let report = stream.push(FrameInput { mask, reported: &reported, time_s });
            if report.degraded.is_none() {
                tested += 1;
                alarms += usize::from(report.alarm);
            }
        }
    }
    alarms as f64 / tested as f64
}
