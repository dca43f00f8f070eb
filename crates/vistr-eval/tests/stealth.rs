//! The attacker who knows the detector (`vistr_eval::stealth`): the
//! largest silent scale found is silent through a real stream and 1.2 times
//! it is caught; the worst direction is cheaper than every joint axis; a
//! larger threshold lets more false data through; and on the simulator's
//! small preset the crafted offset, simulated as `AttackSpec::Offset` at the
//! held-out run's index, reproduces that run's masks byte for byte and is
//! silent at `s*` and caught at 1.2 `s*` when streamed as `vistr detect` does.

use std::path::Path;

use vistr_data::{Angles, Dataset, Mask, Run};
use vistr_detect::{Accumulation, Detector, DetectorSettings, FrameInput, ModelInfo, ResidualSettings, TrainingRun};
use vistr_eval::stealth::{
    self, Recording, SearchSettings, Shape, Silence, Stretch, offset_cost, quadratic_form, worst_direction,
};
use vistr_tr::SyntheticArm;

const JOINTS: usize = 3;
const CYCLE: usize = 80;
/// Cycles of the synthetic recording.
const CYCLES: usize = 4;

/// A three-joint synthetic cell with masks of `height` x `width`, at 30 fps.
fn synthetic_cell(height: usize, width: usize) -> ModelInfo {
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
fn nominal_runs(arm: &SyntheticArm, n: usize) -> Vec<TrainingRun> {
    (0..n)
        .map(|k| {
            let (masks, reported) = arm.run(k);
            TrainingRun { id: format!("nominal-{k}"), masks, reported }
        })
        .collect()
}

fn arm() -> SyntheticArm {
    SyntheticArm { height: 48, width: 64, joints: JOINTS, cycle_length: CYCLE, seed: 4 }
}

fn detector(residuals: ResidualSettings, accumulation: Accumulation) -> Detector {
    let runs = nominal_runs(&arm(), 8);
    let base = if residuals.name() == "phase" { DetectorSettings::default() } else { DetectorSettings::paper() };
    // The synthetic arm has no static base for the camera checks to watch
    // (they would call most frames occluded).
    let settings = DetectorSettings { residuals, accumulation, alpha: 0.02, camera: None, ..base };
    settings.fit(synthetic_cell(48, 64), &runs, &|_, _, _| {}).expect("the detector fits")
}

/// New cycles of the arm (runs 20..24), back to back, with the masks of
/// `dropouts` empty (the tracker lost the arm): masks, reported angles.
fn inputs(dropouts: &[usize]) -> (Vec<Mask>, Angles) {
    let (mut masks, mut reported) = (Vec::new(), Angles::from_rows(JOINTS, Vec::new()));
    for run in 20..20 + CYCLES {
        let (m, a) = arm().run(run);
        masks.extend(m);
        reported.append(&a);
    }
    for &t in dropouts {
        masks[t] = Mask::new(48, 64);
    }
    (masks, reported)
}

fn recording_with(detector: &Detector, dropouts: &[usize]) -> Recording {
    let (masks, reported) = inputs(dropouts);
    let times = (0..masks.len()).map(|t| t as f64 / 30.0).collect();
    Recording::new(detector, "synthetic", times, reported, None, masks.into_iter().map(Ok)).expect("a recording")
}

fn recording(detector: &Detector) -> Recording {
    recording_with(detector, &[])
}

fn stretch(first_cycle: usize, cycles: usize) -> Stretch {
    let starts: Vec<usize> = (0..CYCLES).map(|c| c * CYCLE).collect();
    Stretch::of_cycles(0, &starts, CYCLES * CYCLE, first_cycle, cycles).expect("inside the recording")
}

/// The phase-indexed CUSUM (vistr's default) and the paper's MVGP per frame:
/// the exact replay and the linear one.
fn detectors() -> Vec<(&'static str, Detector)> {
    vec![
        ("phase-cusum", detector(ResidualSettings::phase(), Accumulation::Cusum { k: 0.5 })),
        ("mvgp-per-frame", detector(ResidualSettings::mvgp(), Accumulation::PerFrame)),
    ]
}

#[test]
fn a_silent_scale_is_silent_through_a_stream_and_a_fifth_more_is_caught() {
    for (name, d) in detectors() {
        let rec = recording(&d);
        let shapes = [Shape::Bias { joint: 0 }, Shape::Constant { direction: worst_direction(&d).unwrap() }];
        for shape in &shapes {
            for s in [stretch(1, 1), stretch(2, 2)] {
                let found = stealth::search(&rec, &s, shape, &SearchSettings::default(), None).unwrap();
                let what = format!("{name}, {shape:?}, cycles {}..{}", s.first_cycle, s.first_cycle + s.cycles);
                assert!(found.scale_deg > 0.0 && found.caught_deg.is_some(), "{what}: {found:?}");
                let verified = found.verified.expect("verified");
                assert!(verified.agrees(), "{what}: {verified:?}");
                let unit = shape.unit(&rec, &s).unwrap();
                let at = |factor: f64| {
                    let delta = stealth::Silent::delta_deg(&unit, found.sign * found.scale_deg * factor);
                    rec.stream_check(&s, &delta, Silence::Frames, false).unwrap()
                };
                assert!(at(1.0).silent(), "{what}: s* = {} adds alarms", found.scale_deg);
                assert!(!at(1.2).silent(), "{what}: 1.2 s* = {} is silent", 1.2 * found.scale_deg);
            }
        }
    }
}

#[test]
fn counting_alarm_episodes_lets_at_least_as_much_through_and_a_stream_agrees() {
    for (name, d) in detectors() {
        let rec = recording(&d);
        let shapes = Shape::all(&d).unwrap();
        let stretches = [stretch(1, 1), stretch(1, 3)];
        let run = |silence| {
            let settings = SearchSettings { silence, ..SearchSettings::default() };
            stealth::search_all(std::slice::from_ref(&rec), &stretches, &shapes, &settings, None).unwrap()
        };
        let (frames, episodes) = (run(Silence::Frames), run(Silence::Episodes));
        for (a, b) in frames.iter().zip(&episodes) {
            let what = format!("{name}, {} on {:?}: {} / {}", a.shape_name, a.stretch, a.scale_deg, b.scale_deg);
            assert!(b.scale_deg >= a.scale_deg * (1.0 - 1e-9), "{what}");
            assert!(b.verified.unwrap().agrees(), "{what}: {:?}", b.verified);
        }
    }
}

#[test]
fn the_worst_direction_is_cheaper_than_every_axis_and_lets_more_through() {
    for (name, d) in detectors() {
        let q = offset_cost(&d).unwrap();
        let v = worst_direction(&d).unwrap();
        let norm: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "{name}: |v| = {norm}");
        let worst = quadratic_form(&q, &v);
        let axes: Vec<f64> = (0..JOINTS).map(|j| q[(j, j)]).collect();
        assert!(axes.iter().all(|&a| worst < a), "{name}: v'Qv = {worst}, axes {axes:?}");
        // Any other unit direction costs at least as much.
        for k in 0..50 {
            let u: Vec<f64> = (0..JOINTS).map(|j| ((k * 7 + j * 3) as f64 * 0.77).sin()).collect();
            let n = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            let u: Vec<f64> = u.iter().map(|x| x / n).collect();
            assert!(worst <= quadratic_form(&q, &u) * (1.0 + 1e-12), "{name}: {u:?} is cheaper");
        }
        // On the detector itself: a constant offset along v gets further
        // (degrees) than a bias on the most expensive joint.
        let rec = recording(&d);
        let dearest = (0..JOINTS).max_by(|&a, &b| axes[a].total_cmp(&axes[b])).unwrap();
        let settings = SearchSettings { verify: false, ..SearchSettings::default() };
        let s = stretch(1, 2);
        let along_v = stealth::search(&rec, &s, &Shape::Constant { direction: v.clone() }, &settings, None).unwrap();
        let axis = stealth::search(&rec, &s, &Shape::Bias { joint: dearest }, &settings, None).unwrap();
        assert!(
            along_v.scale_deg > axis.scale_deg,
            "{name}: along v {} deg, on joint {dearest} {} deg",
            along_v.scale_deg,
            axis.scale_deg
        );
    }
}

#[test]
fn a_larger_threshold_gives_a_larger_envelope() {
    for (name, d) in detectors() {
        let mut parts = d.parts().clone();
        parts.threshold.value *= 1.5;
        let lenient = Detector::from_parts(parts).unwrap();
        let shapes = Shape::all(&d).unwrap();
        let stretches = [stretch(1, 1), stretch(2, 1), stretch(1, 3)];
        let settings = SearchSettings { verify: false, ..SearchSettings::default() };
        let run = |d: &Detector| {
            let rec = recording(d);
            let found = stealth::search_all(std::slice::from_ref(&rec), &stretches, &shapes, &settings, None);
            stealth::envelopes(&found.unwrap())
        };
        let (strict, loose) = (run(&d), run(&lenient));
        assert_eq!(strict.len(), loose.len());
        let mut larger = 0;
        for (a, b) in strict.iter().zip(&loose) {
            assert_eq!((&a.shape, a.cycles), (&b.shape, b.cycles));
            let what = format!(
                "{name}, {} over {} cycles: {:?} at h, {:?} at 1.5 h",
                a.shape, a.cycles, a.scale_deg, b.scale_deg
            );
            assert!(b.scale_deg.median >= a.scale_deg.median, "{what}");
            // Where the strict detector caught every stretch, the lenient one lets more through.
            if a.unbounded == 0 {
                assert!(b.scale_deg.median > a.scale_deg.median, "{what}");
                larger += 1;
            }
        }
        // Not vacuous: at least the biases on the joints were caught.
        assert!(larger >= JOINTS, "{name}: only {larger} envelopes bounded");
    }
}

/// Dropped-out frames of the recording in the camera test.
const DROPOUTS: [usize; 4] = [120, 121, 200, 290];

/// The added alarms of `delta_deg` (stretch frames x `J`) on `stretch` of the
/// synthetic recording with [`DROPOUTS`], through a real stream on the real masks.
fn added_alarms(detector: &Detector, s: &Stretch, delta_deg: &Angles) -> usize {
    let (masks, angles) = inputs(&DROPOUTS);
    let (mut clean, mut attacked) = (detector.stream(), detector.stream());
    let mut added = 0;
    for (t, mask) in masks.iter().enumerate().take(s.end) {
        let reported = angles.frame(t);
        let time_s = t as f64 / 30.0;
        let nominal = clean.push(FrameInput { mask, reported, time_s }).alarm;
        let mut false_data = reported.to_vec();
        if t >= s.start {
            let k = t - s.start;
            for (a, d) in false_data.iter_mut().zip(delta_deg.frame(k)) {
                *a += d.to_radians();
            }
        }
        let alarm = attacked.push(FrameInput { mask, reported: &false_data, time_s }).alarm;
        added += usize::from(alarm && !nominal);
    }
    added
}

#[test]
fn the_camera_checks_withdrawals_are_replayed_and_the_real_detector_agrees() {
    // The camera checks call an empty mask a fault, and the stream then
    // withdraws the evidence of the frames before it: the search must too.
    let runs = nominal_runs(&arm(), 8);
    let settings = DetectorSettings { alpha: 0.02, ..DetectorSettings::default() };
    assert!(settings.camera.is_some());
    let d = settings.fit(synthetic_cell(48, 64), &runs, &|_, _, _| {}).unwrap();
    let rec = recording_with(&d, &DROPOUTS);
    assert!(rec.withdrawals() >= 3, "{} withdrawals", rec.withdrawals());
    assert_eq!(rec.exact_frames(), rec.len(), "{:?}", rec.departure());
    let shape = Shape::Constant { direction: worst_direction(&d).unwrap() };
    for s in [stretch(1, 1), stretch(1, 3)] {
        let found = stealth::search(&rec, &s, &shape, &SearchSettings::default(), None).unwrap();
        assert!(found.verified.unwrap().agrees(), "{found:?}");
        let unit = shape.unit(&rec, &s).unwrap();
        for (factor, silent) in [(1.0, true), (1.2, false)] {
            let delta = stealth::Silent::delta_deg(&unit, found.sign * found.scale_deg * factor);
            let added = added_alarms(&d, &s, &delta);
            assert_eq!(added == 0, silent, "{factor} s* = {}: {added} alarms added", factor * found.scale_deg);
        }
    }
}

/// The masks of a run, decoded.
fn masks(run: &Run) -> Vec<Mask> {
    run.masks().collect::<Result<_, _>>().unwrap()
}

/// Alarms per frame of `run` streamed through a fresh stream as `vistr detect` does.
fn detect(detector: &Detector, run: &Run) -> Vec<bool> {
    let mut stream = detector.stream();
    masks(run)
        .iter()
        .enumerate()
        .map(|(k, mask)| {
            stream.push(FrameInput { mask, reported: run.reported().frame(k), time_s: run.times()[k] }).alarm
        })
        .collect()
}

/// The bytes of every mask file of a run, in order.
fn mask_bytes(root: &Path, id: &str) -> Vec<Vec<u8>> {
    let dir = root.join("runs").join(id).join("masks");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.iter().map(|f| std::fs::read(f).unwrap()).collect()
}

#[test]
fn the_crafted_offset_simulated_is_silent_at_the_scale_found_and_caught_a_fifth_larger() {
    use vistr_sim::{AttackSpec, InjectionProfile, Preset, RunKindSpec, RunSpec, SimConfig, Simulator};
    const SEED: u64 = 3;
    let dir = tempfile::tempdir().unwrap();
    // The fit runs and the first held-out run only: the random streams are
    // keyed by (seed, run index), so these runs are the preset's own.
    let mut config = SimConfig::preset(Preset::Small);
    let index = config.runs.iter().position(|r| r.id == "holdout-0").unwrap();
    config.runs.truncate(index + 1);
    let clean = dir.path().join("clean");
    vistr_sim::simulate(config.clone(), SEED, &clean, |_| {}).unwrap();
    let dataset = Dataset::open(&clean).unwrap();
    let fit: Vec<TrainingRun> = dataset.fit_runs().map(|r| TrainingRun::from_run(r, || {}).unwrap()).collect();
    let d = DetectorSettings::default()
        .fit(ModelInfo::of_dataset(dataset.info()), &fit, &|_, _, _| {})
        .expect("the default detector fits the small preset");

    let holdout = dataset.run("holdout-0").unwrap();
    let rec = Recording::new(
        &d,
        holdout.id(),
        holdout.times().to_vec(),
        holdout.reported().clone(),
        holdout.truth().cloned(),
        holdout.masks(),
    )
    .unwrap();
    let trace = Simulator::new(config.clone()).unwrap().trace(index, SEED).unwrap();
    // The last cycle: the simulator's step lasts to the end of the run.
    let cycles = trace.cycle_start_frames.len();
    let s = Stretch::of_cycles(0, &trace.cycle_start_frames, rec.len(), cycles - 1, 1).unwrap();
    let shape = Shape::Constant { direction: worst_direction(&d).unwrap() };
    let found = stealth::search(&rec, &s, &shape, &SearchSettings::default(), None).unwrap();
    assert!(found.verified.unwrap().agrees(), "{found:?}");
    let offsets = found.offsets_deg.clone().unwrap();
    let nominal = detect(&d, holdout);

    for (factor, silent) in [(1.0, true), (1.2, false)] {
        let mut attacked = config.clone();
        attacked.runs[index] = RunSpec {
            id: "stealth".into(),
            cycles: config.runs[index].cycles,
            kind: RunKindSpec::Attack(AttackSpec::Offset {
                offsets_deg: offsets.iter().map(|o| o * factor).collect(),
                profile: InjectionProfile::Step,
                onset_cycle: cycles - 1,
            }),
            fault: None,
        };
        let root = dir.path().join(format!("x{factor}"));
        vistr_sim::simulate(attacked, SEED, &root, |_| {}).unwrap();
        let data = Dataset::open(&root).unwrap();
        let run = data.run("stealth").unwrap();
        assert_eq!(run.info().attack().unwrap().onset_frame, s.start);
        assert_eq!(mask_bytes(&root, "stealth"), mask_bytes(&clean, "holdout-0"), "the masks differ");
        // Only the reported angles of the stretch moved, by the offsets.
        for k in 0..run.len() {
            let (a, b) = (run.reported().frame(k), holdout.reported().frame(k));
            for c in 0..a.len() {
                let added = if k >= s.start { (offsets[c] * factor).to_radians() } else { 0.0 };
                assert!((a[c] - b[c] - added).abs() < 1e-12, "frame {k}, joint {c}: {} vs {}", a[c], b[c]);
            }
        }
        let alarms = detect(&d, run);
        let added = (s.start..s.end).filter(|&k| alarms[k] && !nominal[k]).count();
        assert_eq!(added == 0, silent, "{factor} s* = {} deg: {added} alarms added", factor * found.scale_deg);
        // Nothing moves before the onset.
        assert_eq!(alarms[..s.start], nominal[..s.start]);
    }
}
