//! Camera faults told apart from attacks, from the mask alone: a bumped camera is
//! re-registered and then tested as before, an empty or foreign mask is `tracker_lost`
//! (never an attack alarm), an occluder is flagged, a long blind stretch raises
//! `vision_lost` and the stream resumes after it, the controller's stream never changes a
//! camera verdict, and the camera template survives a model file.
//!
//! The cell: a two-link arm on a fixed base, seen from above (60 x 80 masks). The base is
//! the static region; the arm swings over the floor beside it.

// The faults are placed at frame indices, which the loops name.
#![allow(clippy::needless_range_loop)]

use vistr_data::{Angles, Mask};
use vistr_detect::{
    Degradation, DetectError, Detector, DetectorParts, DetectorSettings, DetectorStream, FrameInput, FrameReport,
    ModelInfo, TrainingRun,
};

const H: usize = 60;
const W: usize = 80;
const J: usize = 2;
const FPS: f64 = 30.0;

fn info() -> ModelInfo {
    ModelInfo {
        robot: "two-link".into(),
        joints: vec!["yaw".into(), "elbow".into()],
        fps: FPS,
        height: H,
        width: W,
        object_ids: None,
    }
}

/// Deterministic noise in [-0.5, 0.5).
fn noise(seed: u64, k: u64) -> f64 {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 31;
    x = x.wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

/// A cycle's joint angles: a hold at home for `hold` frames, a swing out over 30, a hold of
/// 8, a swing back over 30; run `run` moves a little differently.
fn cycle_angles(run: u64, hold: usize) -> Vec<[f64; J]> {
    let home = [-0.7, 0.5];
    let away = [0.6 + 0.02 * noise(run, 1), -0.4 + 0.02 * noise(run, 2)];
    let ease = |s: f64| s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
    let between = |a: [f64; J], b: [f64; J], s: f64| [a[0] + (b[0] - a[0]) * ease(s), a[1] + (b[1] - a[1]) * ease(s)];
    let mut out = vec![home; hold];
    out.extend((0..30).map(|k| between(home, away, k as f64 / 29.0)));
    out.extend(std::iter::repeat_n(away, 8));
    out.extend((0..30).map(|k| between(away, home, k as f64 / 29.0)));
    out
}

/// The mask of the base (rows 40..56, columns 30..50) and the arm at `q`.
fn render(q: [f64; J]) -> Mask {
    let root = (42.0, 40.0);
    let elbow = (root.0 - 20.0 * q[0].cos(), root.1 + 20.0 * q[0].sin());
    let hand = (elbow.0 - 12.0 * (q[0] + q[1]).cos(), elbow.1 + 12.0 * (q[0] + q[1]).sin());
    let near = |p: (f64, f64), a: (f64, f64), b: (f64, f64), r: f64| {
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let s = (((p.0 - a.0) * ex + (p.1 - a.1) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
        (p.0 - a.0 - s * ex).powi(2) + (p.1 - a.1 - s * ey).powi(2) <= r * r
    };
    Mask::from_fn(H, W, |r, c| {
        let p = (r as f64 + 0.5, c as f64 + 0.5);
        (40..56).contains(&r) && (30..50).contains(&c) || near(p, root, elbow, 3.0) || near(p, elbow, hand, 2.5)
    })
}

/// Masks and reported angles (true angles plus encoder noise) of cycles with these holds.
fn recording(first_run: u64, holds: &[usize]) -> (Vec<Mask>, Vec<f64>) {
    let (mut masks, mut reported) = (Vec::new(), Vec::new());
    for (k, &hold) in holds.iter().enumerate() {
        let run = first_run + k as u64;
        for (t, q) in cycle_angles(run, hold).into_iter().enumerate() {
            masks.push(render(q));
            reported.extend(q.iter().enumerate().map(|(j, a)| a + 2e-3 * noise(run, 100 + (t * J + j) as u64)));
        }
    }
    (masks, reported)
}

fn detector() -> Detector {
    let runs: Vec<TrainingRun> = (0..8u64)
        .map(|k| {
            let (masks, reported) = recording(k, &[3 + (k as usize % 4)]);
            TrainingRun { id: format!("nominal-{k}"), masks, reported: Angles::from_rows(J, reported) }
        })
        .collect();
    let settings = DetectorSettings { alpha: 0.02, ..DetectorSettings::default() };
    settings.fit(info(), &runs, &|_, _, _| {}).expect("the detector fits")
}

/// `mask` as a camera moved by `(dx, dy)` pixels sees it.
fn shifted(mask: &Mask, (dx, dy): (isize, isize)) -> Mask {
    Mask::from_fn(H, W, |r, c| {
        let (r, c) = (r as isize - dy, c as isize - dx);
        r >= 0 && c >= 0 && (r as usize) < H && (c as usize) < W && mask.get(r as usize, c as usize)
    })
}

/// Streams `masks` with `reported` (frames x J) at 30 fps.
fn stream(d: &Detector, masks: &[Mask], reported: &[f64]) -> Vec<FrameReport> {
    let mut s = d.stream();
    masks
        .iter()
        .enumerate()
        .map(|(t, mask)| s.push(FrameInput { mask, reported: &reported[t * J..(t + 1) * J], time_s: t as f64 / FPS }))
        .collect()
}

fn tag(r: &FrameReport) -> &'static str {
    r.degraded.as_ref().map_or("", Degradation::tag)
}

fn alarms(reports: &[FrameReport]) -> usize {
    reports.iter().filter(|r| r.alarm).count()
}

#[test]
fn the_synthetic_cell_is_quiet_and_its_camera_template_registers() {
    let d = detector();
    let camera = d.parts().camera.as_ref().expect("a camera template");
    assert!(camera.registers, "{}", camera.describe());
    let (masks, reported) = recording(30, &[4, 6, 3, 5]);
    let reports = stream(&d, &masks, &reported);
    assert!(reports.iter().all(|r| r.degraded.is_none() && r.camera_shift == (0, 0) && !r.vision_lost));
    assert!(alarms(&reports) * 20 <= reports.len(), "{} alarms on {} clean frames", alarms(&reports), reports.len());
}

#[test]
fn a_shifted_camera_is_re_registered_and_then_tested_normally() {
    let d = detector();
    let (masks, mut reported) = recording(30, &[4, 6, 3, 5]);
    let bump = 100;
    let moved: Vec<Mask> =
        masks.iter().enumerate().map(|(t, m)| if t >= bump { shifted(m, (2, 1)) } else { m.clone() }).collect();
    let reports = stream(&d, &moved, &reported);
    let first = reports.iter().position(|r| r.camera_shift == (2, 1)).expect("re-registered at (2, 1)");
    let settle = d.parts().camera.as_ref().unwrap().settings.settle_frames;
    assert!((bump + settle..bump + 2 * settle).contains(&first), "re-registered at frame {first}");
    // While the move is established, the frames are camera_moved, not tested.
    for r in &reports[bump + 1..first] {
        assert_eq!(tag(r), "camera_moved", "frame {}", r.frame);
        assert!(!r.alarm);
    }
    // After it, every frame is tested as before, and is quiet.
    let after = &reports[first..];
    for r in after {
        assert!(
            r.degraded.is_none() && r.camera_shift == (2, 1),
            "frame {}: {:?} at {:?}",
            r.frame,
            r.degraded,
            r.camera_shift
        );
    }
    assert!(alarms(after) * 20 <= after.len(), "{} alarms on {} re-registered frames", alarms(after), after.len());
    // Without the camera checks the same frames alarm: the test can fail.
    let blind = Detector::from_parts(DetectorParts { camera: None, ..d.parts().clone() }).unwrap();
    let unregistered = stream(&blind, &moved, &reported);
    assert!(alarms(&unregistered[first..]) * 2 > after.len(), "without re-registration the shift alarms");
    // False data after the re-registration is still caught.
    let onset = first + 60;
    for t in onset..masks.len() {
        reported[t * J] += 0.15;
    }
    let attacked = stream(&d, &moved, &reported);
    assert!(alarms(&attacked[onset..]) * 2 > masks.len() - onset, "an attack on a re-registered camera is caught");
}

#[test]
fn an_empty_or_foreign_mask_is_tracker_lost_and_never_an_attack_alarm() {
    let d = detector();
    let (mut masks, reported) = recording(30, &[4, 6, 3, 5]);
    // The tracker loses the arm: empty masks, then blobs in the corners (something else).
    let blobs = Mask::from_fn(H, W, |r, c| (r < 6 && c < 8) || (r > 52 && c > 70));
    for t in 60..80 {
        masks[t] = Mask::new(H, W);
    }
    for t in 150..170 {
        masks[t] = blobs.clone();
    }
    let reports = stream(&d, &masks, &reported);
    for t in 60..80 {
        assert_eq!(tag(&reports[t]), "empty_mask", "frame {t}");
    }
    for t in 150..170 {
        assert_eq!(tag(&reports[t]), "tracker_lost", "frame {t}");
    }
    assert!(reports.iter().all(|r| !r.alarm || r.degraded.is_none()));
    assert!(alarms(&reports) * 20 <= reports.len(), "{} alarms", alarms(&reports));
    // Shorter than the limit: vision is not lost.
    assert!(reports.iter().all(|r| !r.vision_lost));
}

#[test]
fn an_occluder_over_the_arm_or_the_base_is_flagged() {
    let d = detector();
    let (mut masks, reported) = recording(30, &[4, 6, 3, 5]);
    // A box sweeps over the arm's path (it hides what is behind it), then one stands on the base.
    let hidden = |t: usize| {
        let left = 10 + 2 * (t - 100);
        move |r: usize, c: usize| (8..40).contains(&r) && (left..left + 14).contains(&c)
    };
    let mut hides = Vec::new();
    for t in 100..125 {
        let box_at = hidden(t);
        let before = masks[t].count_ones();
        masks[t] = Mask::from_fn(H, W, |r, c| masks[t].get(r, c) && !box_at(r, c));
        hides.push((t, before - masks[t].count_ones(), before));
    }
    for t in 200..215 {
        masks[t] = Mask::from_fn(H, W, |r, c| masks[t].get(r, c) && !((46..56).contains(&r) && (30..44).contains(&c)));
    }
    let reports = stream(&d, &masks, &reported);
    // Every frame whose box hides a tenth of the robot is flagged.
    for &(t, lost, of) in &hides {
        if lost * 10 >= of {
            assert_eq!(tag(&reports[t]), "occluded", "frame {t}: {lost} of {of} pixels hidden");
        }
    }
    assert!(hides.iter().filter(|h| h.1 * 10 >= h.2).count() >= 5, "the box hides the arm on some frames");
    for t in 200..215 {
        assert!(
            matches!(reports[t].degraded, Some(Degradation::Occluded { range: None, trailing: false, .. })),
            "frame {t}: {:?}",
            reports[t].degraded
        );
    }
    assert!(reports.iter().all(|r| !r.alarm || r.degraded.is_none()));
    assert!(alarms(&reports) * 20 <= reports.len(), "{} alarms", alarms(&reports));
}

#[test]
fn a_long_blind_stretch_raises_vision_lost_and_the_attack_is_caught_after_it() {
    let d = detector();
    let (mut masks, mut reported) = recording(30, &[4, 6, 3, 5, 4]);
    // False data from frame 100 on; the camera is blinded from 110 for 3 s.
    let (onset, from, to) = (100, 110, 200);
    for t in onset..masks.len() {
        reported[t * J] += 0.15;
    }
    for t in from..to {
        masks[t] = Mask::new(H, W);
    }
    let reports = stream(&d, &masks, &reported);
    let settings = d.parts().camera.as_ref().unwrap().settings;
    let (limit, guard) = (settings.vision_lost_s, settings.guard_frames);
    for (t, r) in reports.iter().enumerate() {
        // Vision is lost once the camera has vouched for no frame for longer than the limit;
        // the frames just before a fault are suspect, and count as blind.
        let blind_for = (t as f64 - (from - 1 - guard) as f64) / FPS;
        let expected = (from..to).contains(&t) && blind_for > limit + 1e-9;
        assert_eq!(r.vision_lost, expected, "frame {t}");
    }
    assert!(reports[from..to].iter().all(|r| !r.alarm));
    // After vision returns the stream re-acquires the phase and the attack is caught again.
    let after = &reports[to..];
    assert!(after.iter().all(|r| r.degraded.is_none()));
    assert!(
        alarms(after) * 10 > 8 * after.len(),
        "{} of {} frames after vision returned alarm",
        alarms(after),
        after.len()
    );
}

#[test]
fn the_controller_stream_never_changes_a_camera_verdict() {
    let d = detector();
    let (mut masks, reported) = recording(30, &[4, 6, 3, 5]);
    for t in 60..75 {
        masks[t] = Mask::new(H, W);
    }
    for t in 120..masks.len() {
        masks[t] = shifted(&masks[t], (-1, 2));
    }
    for t in 240..250 {
        masks[t] = Mask::from_fn(H, W, |r, c| masks[t].get(r, c) && !((44..56).contains(&r) && (30..42).contains(&c)));
    }
    let frozen: Vec<f64> = (0..masks.len()).flat_map(|_| reported[..J].to_vec()).collect();
    let offset: Vec<f64> = reported.iter().enumerate().map(|(k, a)| if k % J == 1 { a - 0.3 } else { *a }).collect();
    let verdicts = |reported: &[f64]| -> Vec<_> {
        stream(&d, &masks, reported)
            .iter()
            .map(|r| (r.degraded.clone().filter(Degradation::is_camera), r.camera_shift, r.vision_lost, r.phase))
            .collect()
    };
    let honest = verdicts(&reported);
    assert!(honest.iter().any(|v| v.0.is_some()) && honest.iter().any(|v| v.1 == (-1, 2)), "the faults are seen");
    assert_eq!(honest, verdicts(&frozen));
    assert_eq!(honest, verdicts(&offset));
}

#[test]
fn the_camera_template_survives_a_model_file_and_so_does_a_registered_stream() {
    let d = detector();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.vmodel");
    d.save(&path).unwrap();
    let loaded = Detector::load(&path).unwrap();
    assert_eq!(loaded.parts().camera, d.parts().camera);
    assert!(loaded.parts().camera.is_some());
    // A stream cut across a reload keeps its registration.
    let (masks, reported) = recording(30, &[4, 6, 3]);
    let moved: Vec<Mask> =
        masks.iter().enumerate().map(|(t, m)| if t >= 50 { shifted(m, (1, 1)) } else { m.clone() }).collect();
    let whole = stream(&d, &moved, &reported);
    let mut s = d.stream();
    let mut cut = Vec::new();
    for (t, mask) in moved.iter().enumerate() {
        if t == 120 {
            assert_eq!(s.camera_shift(), (1, 1));
            s = DetectorStream::resume(&loaded, &s.checkpoint().unwrap()).unwrap();
        }
        cut.push(s.push(FrameInput { mask, reported: &reported[t * J..(t + 1) * J], time_s: t as f64 / FPS }));
    }
    assert_eq!(cut, whole);
    // A model without a camera template is another model.
    let other = Detector::from_parts(DetectorParts { camera: None, ..d.parts().clone() }).unwrap();
    let refused = DetectorStream::resume(&other, &d.stream().checkpoint().unwrap()).unwrap_err();
    assert!(matches!(refused, DetectError::CheckpointOfAnotherModel { .. }), "{refused}");
}
