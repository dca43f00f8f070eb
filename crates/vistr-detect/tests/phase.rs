//! The phase-indexed residual model with the phase tracked from vision: the
//! phase follows the arm, not the frame count or the controller's stream; it
//! survives a save and load; with a CUSUM it sees a persistent shift far
//! below a frame's spread at a low false-alarm rate.

mod common;

use vistr_detect::{Accumulation, Detector, DetectorSettings, FrameInput, ModelInfo, ResidualSettings, ThresholdRule};
use vistr_tr::SyntheticArm;

const JOINTS: usize = 3;
const CYCLE: usize = 80;

fn arm() -> SyntheticArm {
    SyntheticArm { height: 48, width: 64, joints: JOINTS, cycle_length: CYCLE, seed: 4 }
}

fn info() -> ModelInfo {
    common::synthetic_cell(48, 64)
}

fn detector(residuals: ResidualSettings, accumulation: Accumulation) -> Detector {
    let runs = common::nominal_runs(&arm(), 8);
    // The accumulation is under test here, not the threshold: on 640 calibration frames
    // the bootstrap's threshold at 90 % confidence is 2.6 times the empirical quantile
    // (its draws spread from 707 to 1,968), which would hide the comparison.
    let settings = DetectorSettings {
        residuals,
        accumulation,
        alpha: 0.02,
        threshold: ThresholdRule::Calibrated.into(),
        ..DetectorSettings::default()
    };
    settings.fit(info(), &runs, &|_, _, _| {}).expect("the detector fits")
}

/// Run `run` with its first pose held `hold` frames longer.
fn delayed_run(run: usize, hold: usize) -> (Vec<vistr_data::Mask>, Vec<f64>) {
    let arm = arm();
    let frames: Vec<usize> = std::iter::repeat_n(0, hold).chain(0..CYCLE).collect();
    let angles: Vec<f64> = frames.iter().flat_map(|&t| arm.angles(run, t)).collect();
    let masks = angles.chunks(JOINTS).map(|a| arm.render(a)).collect();
    (masks, angles)
}

#[test]
fn the_phase_follows_the_arm_not_the_frame_count_or_the_controller() {
    let d = detector(ResidualSettings::phase(), Accumulation::PerFrame);
    let (masks, angles) = delayed_run(30, 6);
    let phases = |frozen: bool| -> Vec<u64> {
        let mut stream = d.stream();
        masks
            .iter()
            .enumerate()
            .map(|(t, mask)| {
                // A frozen controller stream (a replay of frame 0) must not move the phase.
                let k = if frozen { 0 } else { t };
                let reported = &angles[k * JOINTS..(k + 1) * JOINTS];
                stream.push(FrameInput { mask, reported, time_s: t as f64 / 30.0 }).phase
            })
            .collect()
    };
    let (honest, frozen) = (phases(false), phases(true));
    assert_eq!(honest, frozen);
    // Mid-cycle, frame 6 + t of the delayed run shows pose t.
    for t in [20usize, 40, 60] {
        assert!(honest[6 + t].abs_diff(t as u64) <= 1, "frame {}: phase {}", 6 + t, honest[6 + t]);
    }
}

#[test]
fn the_phase_template_survives_a_save_and_load() {
    let d = detector(ResidualSettings::phase(), Accumulation::Cusum { k: 0.5 });
    assert!(d.parts().phase.template().is_some());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.vmodel");
    d.save(&path).unwrap();
    let loaded = Detector::load(&path).unwrap();
    assert_eq!(loaded.parts().phase, d.parts().phase);
    assert_eq!(loaded.parts().residuals.name(), "phase");
    // The MVGP is indexed by frame and has no template.
    assert!(detector(ResidualSettings::mvgp(), Accumulation::PerFrame).parts().phase.template().is_none());
}

#[test]
fn a_phase_indexed_cusum_sees_a_shift_of_half_a_spread() {
    let paper = detector(ResidualSettings::mvgp(), Accumulation::PerFrame);
    let cusum = detector(ResidualSettings::phase(), Accumulation::Cusum { k: 0.5 });
    let sd = cusum.parts().summary.sigma_deg2[0][0].sqrt().to_radians();
    let shift = 0.5 * sd;
    let (clean_paper, clean_cusum) =
        (common::alarm_frequency(&paper, &arm(), 0.0), common::alarm_frequency(&cusum, &arm(), 0.0));
    let (hit_paper, hit_cusum) =
        (common::alarm_frequency(&paper, &arm(), shift), common::alarm_frequency(&cusum, &arm(), shift));
    assert!(clean_paper < 0.1 && clean_cusum < 0.1, "clean: paper {clean_paper}, CUSUM {clean_cusum}");
    assert!(hit_cusum > 0.5 && hit_cusum > 3.0 * hit_paper, "shifted: paper {hit_paper}, CUSUM {hit_cusum}");
}
