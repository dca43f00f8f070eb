//! Camera-side faults, written and read back: each changes exactly the frames its manifest
//! entry says, leaves the reported (and executed) angles as a fault-free run's, and is
//! reproducible from the seed. Dropped frames are absent and their timestamps jump. The
//! crafted-offset attack adds its offsets to the report and nothing else.

use std::path::Path;

use vistr_data::{CacheLocation, Dataset, FaultKind, Mask, OpenOptions, Run, TrackerLossMode};
use vistr_sim::{
    AttackSpec, FaultSpec, InjectionProfile, Preset, RunKindSpec, RunSpec, SimConfig, Simulator, Split, simulate,
};

/// The small preset's run `id`, alone in its configuration (so at run index 0).
fn small_run(id: &str) -> RunSpec {
    SimConfig::preset(Preset::Small).runs.into_iter().find(|r| r.id == id).unwrap_or_else(|| panic!("no run {id}"))
}

fn config_of(runs: Vec<RunSpec>) -> SimConfig {
    SimConfig { runs, ..SimConfig::preset(Preset::Small) }
}

fn open(root: &Path) -> Dataset {
    Dataset::load(root, &OpenOptions { cache: CacheLocation::Off }).unwrap()
}

fn masks(run: &Run) -> Vec<Mask> {
    run.masks().map(Result::unwrap).collect()
}

/// Simulates `run` and the same run without its fault, both at run index 0 (the same random
/// streams), and returns both datasets.
fn with_and_without_fault(run: RunSpec, seed: u64) -> (tempfile::TempDir, Dataset, Dataset) {
    let tmp = tempfile::tempdir().unwrap();
    let clean = RunSpec { fault: None, ..run.clone() };
    simulate(config_of(vec![run]), seed, &tmp.path().join("faulted"), |_| {}).unwrap();
    simulate(config_of(vec![clean]), seed, &tmp.path().join("clean"), |_| {}).unwrap();
    let (faulted, clean) = (open(&tmp.path().join("faulted")), open(&tmp.path().join("clean")));
    (tmp, faulted, clean)
}

/// The angles of both runs agree frame for frame (same rows, same numbers).
fn same_angles(a: &Run, b: &Run) {
    assert_eq!(a.len(), b.len());
    assert_eq!(a.reported(), b.reported(), "reported angles of {}", a.id());
    assert_eq!(a.truth(), b.truth(), "executed angles of {}", a.id());
    assert_eq!(a.times(), b.times());
}

/// The frames whose masks differ between two runs of the same length.
fn differing(a: &[Mask], b: &[Mask]) -> Vec<usize> {
    assert_eq!(a.len(), b.len());
    (0..a.len()).filter(|&k| a[k] != b[k]).collect()
}

#[test]
fn a_bump_changes_every_frame_from_its_onset_to_the_end_of_the_run() {
    let run = small_run("fault-bump-1px");
    let Some(FaultSpec::Bump { onset_s, .. }) = run.fault else { panic!("{run:?}") };
    let (_tmp, faulted, clean) = with_and_without_fault(run, 11);
    let (f, c) = (&faulted.runs()[0], &clean.runs()[0]);
    same_angles(f, c);
    let fault = f.info().fault().unwrap();
    assert_eq!(fault.kind, FaultKind::Bump);
    assert_eq!(fault.onset_frame, (onset_s * 30.0).round() as usize);
    assert_eq!(fault.end_frame, f.len());
    assert_eq!(fault.extra["shift_px"], serde_json::json!([1.0, 1.0]));
    // Cycle 1 of 4, mid-run.
    assert!(fault.onset_frame > 150 && fault.onset_frame < 300, "{}", fault.onset_frame);
    assert_eq!(differing(&masks(f), &masks(c)), (fault.onset_frame..f.len()).collect::<Vec<_>>());
    assert!(f.info().attack().is_none() && !f.info().is_fit());
}

#[test]
fn a_knocked_camera_shifts_and_rotates_its_image() {
    let sim = Simulator::new(SimConfig::preset(Preset::Paper)).unwrap();
    let camera = sim.camera();
    let k = camera.intrinsics();
    // Points seen at the principal point and 100 px right of it.
    let centre = camera.ray_at(k.cx, k.cy);
    let right = camera.ray_at(k.cx + 100.0, k.cy);
    let at = |ray: &vistr_sim::Ray| ray.origin + ray.dir * 2.0;
    let shifted = camera.bumped([2.0, -3.0], 0.0);
    let (u, v) = shifted.project(&at(&centre)).unwrap();
    assert!((u - k.cx - 2.0).abs() < 1e-9 && (v - k.cy + 3.0).abs() < 1e-9, "({u}, {v})");
    // Away from the axis a turn shifts a little more (by 1/cos² of the angle off the axis).
    let (u, _) = shifted.project(&at(&right)).unwrap();
    let grow = 1.0 + (100.0 / k.fx).powi(2);
    assert!((u - k.cx - 100.0 - 2.0 * grow).abs() < 0.01, "{u}");
    let rotated = camera.bumped([0.0, 0.0], 0.5);
    let (u, v) = rotated.project(&at(&right)).unwrap();
    let a = 0.5f64.to_radians();
    assert!((u - k.cx - 100.0 * a.cos()).abs() < 1e-6 && (v - k.cy - 100.0 * a.sin()).abs() < 1e-6, "({u}, {v})");
}

/// `b` grown by `d` pixels, brute force: a pixel is set when a set pixel of `b` lies within
/// `d` rows and columns of it.
fn grown(b: &Mask, d: usize) -> Mask {
    Mask::from_fn(b.height(), b.width(), |r, c| {
        (r.saturating_sub(d)..=(r + d).min(b.height() - 1))
            .any(|rr| (c.saturating_sub(d)..=(c + d).min(b.width() - 1)).any(|cc| b.get(rr, cc)))
    })
}

#[test]
fn an_occlusion_changes_the_frames_where_the_occluder_meets_the_robot() {
    let run = small_run("fault-occlusion-r1");
    let spec = run.fault.clone().unwrap();
    let FaultSpec::Occlusion { leak_px, .. } = spec else { panic!() };
    let config = config_of(vec![run.clone()]);
    let sim = Simulator::new(config).unwrap();
    let trace = sim.trace(0, 4).unwrap();
    let (_tmp, faulted, clean) = with_and_without_fault(run, 4);
    let (f, c) = (&faulted.runs()[0], &clean.runs()[0]);
    same_angles(f, c);
    let fault = f.info().fault().unwrap();
    assert_eq!(fault.kind, FaultKind::Occlusion);
    assert_eq!(fault.extra["occluder"]["shape"], "arm");
    let (fm, cm) = (masks(f), masks(c));
    let d = leak_px.round() as usize;
    let mut changed = Vec::new();
    for (k, faulted_mask) in fm.iter().enumerate() {
        let occluder = spec.occluder_mask(trace.times_s[k], 120, 160);
        assert_eq!(occluder.is_some(), fault.contains(k), "frame {k}: the occluder is in view exactly in the span");
        let Some(occluder) = occluder else { continue };
        assert!(occluder.count_ones() > 0, "frame {k}: the occluder is in the image");
        let robot = sim.render_clean(trace.truth.frame(k), trace.grip[k]);
        // Before noise the mask changes exactly where the occluder covers the robot or its
        // leak band reaches it; the frame's noise then differs too.
        let near_robot = grown(&robot, d);
        if occluder.iter_ones().any(|(r, c)| near_robot.get(r, c)) {
            changed.push(k);
        }
        // Deep inside the occluder, beyond the leak band (and a pixel of boundary noise) from
        // the visible robot, nothing but a speckle is set.
        let visible = Mask::from_fn(120, 160, |r, c| robot.get(r, c) && !occluder.get(r, c));
        let band = grown(&visible, d + 1);
        let deep = occluder.iter_ones().filter(|&(r, c)| faulted_mask.get(r, c) && !band.get(r, c)).count();
        assert!(deep <= 4, "frame {k}: {deep} occluder pixels in the mask");
    }
    assert!(changed.len() > (fault.end_frame - fault.onset_frame) / 2, "the arm crosses the robot: {changed:?}");
    assert_eq!(differing(&fm, &cm), changed);
}

#[test]
fn a_tracker_loss_empties_or_garbles_exactly_its_frames() {
    for (id, mode) in
        [("fault-tracker-empty", TrackerLossMode::Empty), ("fault-tracker-garbage", TrackerLossMode::Garbage)]
    {
        let (_tmp, faulted, clean) = with_and_without_fault(small_run(id), 2);
        let (f, c) = (&faulted.runs()[0], &clean.runs()[0]);
        same_angles(f, c);
        let fault = f.info().fault().unwrap();
        assert_eq!(fault.kind, FaultKind::TrackerLoss { mode });
        // 1.5 s on the paper cell, shortened with the small preset's faster program.
        assert!((10..=12).contains(&(fault.end_frame - fault.onset_frame)), "{fault:?}");
        let (fm, cm) = (masks(f), masks(c));
        assert_eq!(differing(&fm, &cm), (fault.onset_frame..fault.end_frame).collect::<Vec<_>>(), "{id}");
        for mask in &fm[fault.onset_frame..fault.end_frame] {
            match mode {
                TrackerLossMode::Empty => assert_eq!(mask.count_ones(), 0),
                // Blobs in the margins, where the robot never is.
                TrackerLossMode::Garbage => {
                    assert!(mask.count_ones() > 5);
                    // The robot spans columns 28-124 of 160.
                    assert!(mask.iter_ones().all(|(_, c)| !(28..=125).contains(&c)), "{id}: a blob over the robot");
                }
            }
        }
    }
}

#[test]
fn dropped_frames_are_absent_and_their_timestamps_jump() {
    let (_tmp, faulted, clean) = with_and_without_fault(small_run("fault-dropped-r1"), 6);
    let (f, c) = (&faulted.runs()[0], &clean.runs()[0]);
    let fault = f.info().fault().unwrap();
    let FaultKind::DroppedFrames { gaps } = &fault.kind else { panic!("{fault:?}") };
    let sizes: Vec<usize> = gaps.iter().map(|g| g.missing).collect();
    assert_eq!(sizes, [1, 3, 10, 14, 5], "several short gaps and one of about 2 s (scaled)");
    assert_eq!(f.len() + sizes.iter().sum::<usize>(), c.len());
    assert_eq!(fault.onset_frame, gaps[0].after_frame + 1);
    assert_eq!(fault.end_frame, gaps.last().unwrap().after_frame + 2);
    // Recorded frame i is camera frame source[i].
    let mut source = Vec::new();
    let mut skipped = 0;
    for i in 0..f.len() {
        source.push(i + skipped);
        if let Some(gap) = gaps.iter().find(|g| g.after_frame == i) {
            skipped += gap.missing;
        }
    }
    let (fm, cm) = (masks(f), masks(c));
    for (i, &k) in source.iter().enumerate() {
        assert_eq!(f.reported().frame(i), c.reported().frame(k), "frame {i}");
        assert_eq!(f.truth().unwrap().frame(i), c.truth().unwrap().frame(k));
        assert_eq!(f.times()[i].to_bits(), c.times()[k].to_bits());
        assert!(fm[i] == cm[k], "mask {i} is camera frame {k}'s");
    }
    for i in 1..f.len() {
        let step = (f.times()[i] - f.times()[i - 1]) * 30.0;
        let jump = gaps.iter().find(|g| g.after_frame + 1 == i).map_or(1, |g| g.missing + 1);
        assert!((step - jump as f64).abs() < 1e-3, "frame {i}: time step of {step} frames, expected {jump}");
    }
}

#[test]
fn a_blinded_replay_carries_both_its_attack_and_its_fault() {
    let run = small_run("blind-replay-5cm");
    let (_tmp, faulted, clean) = with_and_without_fault(run, 8);
    let (f, c) = (&faulted.runs()[0], &clean.runs()[0]);
    same_angles(f, c);
    let (attack, fault) = (f.info().attack().unwrap(), f.info().fault().unwrap());
    assert_eq!(attack.severity_cm, Some(5.0));
    assert_eq!(fault.kind, FaultKind::TrackerLoss { mode: TrackerLossMode::Empty });
    // From a little after the onset, for about 20 s of the paper's cell (scaled).
    assert!(fault.onset_frame > attack.onset_frame && fault.onset_frame < attack.onset_frame + 20, "{fault:?}");
    assert_eq!(fault.end_frame - fault.onset_frame, 142);
    let (fm, cm) = (masks(f), masks(c));
    assert_eq!(differing(&fm, &cm), (fault.onset_frame..fault.end_frame).collect::<Vec<_>>());
}

fn read_tree(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push((path.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn faulted_runs_are_reproducible_from_the_seed_whatever_the_thread_count() {
    let runs: Vec<RunSpec> = SimConfig::preset(Preset::Small).runs.into_iter().filter(|r| r.fault.is_some()).collect();
    assert_eq!(runs.len(), 6, "one run of each fault kind and a blinded replay");
    let tmp = tempfile::tempdir().unwrap();
    let write = |threads: usize, seed: u64, name: &str| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let out = tmp.path().join(name);
        pool.install(|| simulate(config_of(runs.clone()), seed, &out, |_| {})).unwrap();
        read_tree(&out)
    };
    let (a, b, c) = (write(1, 5, "a"), write(3, 5, "b"), write(2, 6, "c"));
    assert!(a.len() > 3000);
    assert!(a == b, "same seed, different bytes");
    // Another seed moves everything, the garbage blobs included.
    let garbage = |tree: &[(String, Vec<u8>)]| -> Vec<Vec<u8>> {
        tree.iter().filter(|(p, _)| p.contains("fault-tracker-garbage/masks")).map(|(_, b)| b.clone()).collect()
    };
    assert_ne!(garbage(&a), garbage(&c));
}

#[test]
fn the_paper_presets_faults_stay_in_view_and_in_their_runs() {
    // The paper preset's faults (at 480 x 640) are not simulated whole here; every 8th frame
    // of each fault's span is rendered through the whole pipeline.
    let config = SimConfig::preset(Preset::Paper);
    let sim = Simulator::new(config.clone()).unwrap();
    let mut kinds = std::collections::BTreeMap::new();
    for (r, run) in config.runs.iter().enumerate().filter(|(_, r)| r.fault.is_some()) {
        let trace = sim.trace(r, 0).unwrap();
        let frames = trace.fault.clone().unwrap();
        assert!(frames.onset > trace.cycle_start_frames[1] && frames.onset < trace.cycle_start_frames[3], "{}", run.id);
        *kinds.entry(run.fault.as_ref().unwrap().type_name()).or_insert(0) += 1;
        for k in (frames.onset..frames.end).step_by(8) {
            if trace.recorded.binary_search(&k).is_ok() {
                let mask = sim.frame_mask(&trace, r, k, 0).unwrap();
                assert_eq!((mask.height(), mask.width()), (480, 640));
            }
        }
    }
    let kinds: Vec<(&str, i32)> = kinds.into_iter().collect();
    assert_eq!(kinds, [("bump", 3), ("dropped_frames", 2), ("occlusion", 2), ("tracker_loss", 4)]);
}

#[test]
fn a_crafted_offset_is_added_to_the_report_and_the_arm_moves_nominally() {
    let offsets = vec![0.3, -0.2, 0.0, 0.1, 0.25, -0.05];
    let runs = |kind: RunKindSpec| vec![RunSpec { id: "r".into(), cycles: 3, kind, fault: None }];
    let nominal = Simulator::new(config_of(runs(RunKindSpec::Nominal { split: Split::Holdout }))).unwrap();
    let clean = nominal.trace(0, 3).unwrap();
    for profile in [InjectionProfile::Step, InjectionProfile::Ramp] {
        let attack = AttackSpec::Offset { offsets_deg: offsets.clone(), profile, onset_cycle: 1 };
        let sim = Simulator::new(config_of(runs(RunKindSpec::Attack(attack)))).unwrap();
        let trace = sim.trace(0, 3).unwrap();
        let onset = trace.onset_frame.unwrap();
        assert_eq!(onset, trace.cycle_start_frames[1]);
        assert_eq!(trace.truth, clean.truth, "the arm moves as in the nominal run");
        let n = trace.len();
        for k in 0..n {
            let scale = match (k >= onset, profile) {
                (false, _) => 0.0,
                (true, InjectionProfile::Step) => 1.0,
                (true, InjectionProfile::Ramp) => (k - onset + 1) as f64 / (n - onset) as f64,
            };
            for (j, offset) in offsets.iter().enumerate() {
                let added = (trace.reported.frame(k)[j] - clean.reported.frame(k)[j]).to_degrees();
                assert!((added - scale * offset).abs() < 1e-9, "{profile:?} frame {k} joint {j}: {added}");
            }
        }
    }
    // Written as additive false data, with the offsets.
    let tmp = tempfile::tempdir().unwrap();
    let attack = AttackSpec::Offset { offsets_deg: offsets.clone(), profile: InjectionProfile::Ramp, onset_cycle: 2 };
    simulate(config_of(runs(RunKindSpec::Attack(attack))), 1, &tmp.path().join("d"), |_| {}).unwrap();
    let ds = open(&tmp.path().join("d"));
    let a = ds.runs()[0].info().attack().unwrap();
    assert_eq!(a.kind, vistr_data::AttackKind::Injection);
    assert_eq!((a.extra["form"].as_str(), a.extra["profile"].as_str()), (Some("offset"), Some("ramp")));
    assert_eq!(a.extra["offsets_deg"], serde_json::json!(offsets));

    let bad = AttackSpec::Offset { offsets_deg: vec![1.0; 5], profile: InjectionProfile::Step, onset_cycle: 1 };
    let err = Simulator::new(config_of(runs(RunKindSpec::Attack(bad)))).unwrap_err().to_string();
    assert!(err.contains("runs[0].attack") && err.contains("offsets_deg must be 6 finite values"), "{err}");
}

#[test]
fn faults_that_do_not_fit_their_run_are_refused_naming_the_field() {
    let fault_run = |fault: FaultSpec, split: Split| RunSpec::nominal("f", 2, split).with_fault(fault);
    let loss = |onset_s: f64, duration_s: f64| FaultSpec::TrackerLoss {
        onset_s,
        duration_s,
        mode: vistr_sim::LossMode::Empty,
    };
    // 2 cycles of the small preset: about 300 frames, 10 s.
    let err = |run: RunSpec| {
        let sim = Simulator::new(config_of(vec![run]));
        match sim {
            Err(e) => e.to_string(),
            Ok(sim) => sim.trace(0, 0).map(|_| String::new()).unwrap_or_else(|e| e.to_string()),
        }
    };
    let cases = [
        (fault_run(loss(1.0, 1.0), Split::Fit), "runs[0].fault`: a fit run must be a clean recording"),
        (fault_run(loss(9.0, 5.0), Split::Holdout), "runs[0].fault.onset_s`: frames 270..420 do not lie within"),
        (fault_run(loss(1.01, 0.01), Split::Holdout), "runs[0].fault.duration_s`: 0.01 s covers no frame"),
        (fault_run(loss(-1.0, 1.0), Split::Holdout), "runs[0].fault.onset_s`: must be finite and >= 0"),
        (
            fault_run(FaultSpec::Bump { onset_s: 1.0, shift_px: [80.0, 0.0], rotation_deg: 0.0 }, Split::Holdout),
            "runs[0].fault.shift_px`",
        ),
        (
            fault_run(
                FaultSpec::DroppedFrames {
                    gaps: vec![
                        vistr_sim::DroppedGap { at_s: 2.0, frames: 3 },
                        vistr_sim::DroppedGap { at_s: 2.1, frames: 3 },
                    ],
                },
                Split::Holdout,
            ),
            "runs[0].fault.gaps[1]`: starts at frame 63, touching the gap before",
        ),
        (
            fault_run(
                FaultSpec::DroppedFrames { gaps: vec![vistr_sim::DroppedGap { at_s: 9.9, frames: 30 }] },
                Split::Holdout,
            ),
            "runs[0].fault.gaps[0]`: frames 297..327 must leave a recorded frame",
        ),
    ];
    for (run, expected) in cases {
        let message = err(run);
        assert!(message.contains(expected), "expected {expected:?}, got {message:?}");
    }
}
