//! `import_frames` against a simulated run exported the way a real cell records it: the masks
//! as a SAM-Track folder (5-digit names, an extra `*_new.png`), the controller at 250 Hz on its
//! own clock with its joints in another order, and the camera's frame times.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use vistr_data::{AngleUnit, Dataset, RunKind, Split};
use vistr_import::{FramesImport, JointSelection, Label, RunList, RunSpec, Source, import_frames};
use vistr_sim::{Preset, RunSpec as SimRun, SimConfig, simulate};

/// The controller's clock at the run's first frame.
const CLOCK_START_S: f64 = 1000.25;
const CONTROLLER_HZ: f64 = 250.0;

fn source_dataset(root: &Path) -> Dataset {
    let mut config = SimConfig::preset(Preset::Small);
    config.runs = vec![SimRun::nominal("nominal-00", 1, vistr_sim::Split::Fit)];
    simulate(config, 11, root, |_| {}).unwrap();
    Dataset::open(root).unwrap()
}

/// The joint angle at `t` (seconds of the run) by linear interpolation of the frames: the
/// motion the controller "logs" at its own rate.
fn angle_at(times: &[f64], angles: &[f64], t: f64) -> f64 {
    let k = times.partition_point(|&x| x <= t).clamp(1, times.len() - 1);
    let w = (t - times[k - 1]) / (times[k] - times[k - 1]);
    angles[k - 1] + w * (angles[k] - angles[k - 1])
}

/// Writes the SAM-Track folder, the controller log (degrees, joints reversed, a gap of
/// readings in `gap_s` if given) and the frame times; returns (masks, log, times).
fn export(dataset: &Dataset, folder: &Path, gap_s: Option<(f64, f64)>) -> (PathBuf, PathBuf, PathBuf) {
    let run = &dataset.runs()[0];
    let masks = folder.join("sam-track");
    std::fs::create_dir_all(&masks).unwrap();
    for (k, file) in run.mask_files().iter().enumerate() {
        std::fs::copy(&file.path, masks.join(format!("{k:05}.png"))).unwrap();
    }
    std::fs::write(masks.join("00003_new.png"), b"not a mask: SAM-Track's extras are ignored").unwrap();

    let joints = &dataset.info().joints;
    let times = run.times();
    let mut log = String::from("frame,time_s");
    for joint in joints.iter().rev() {
        write!(log, ",{joint}").unwrap();
    }
    log.push('\n');
    let (first, last) = (times[0] - 0.02, times[times.len() - 1] + 0.02);
    let samples = ((last - first) * CONTROLLER_HZ).ceil() as usize;
    for s in 0..=samples {
        let t = first + s as f64 / CONTROLLER_HZ;
        if gap_s.is_some_and(|(a, b)| a <= t && t < b) {
            continue;
        }
        write!(log, "{s},{:.6}", CLOCK_START_S + t).unwrap();
        for j in (0..joints.len()).rev() {
            let series: Vec<f64> = run.reported().joint(j).collect();
            write!(log, ",{:.9}", angle_at(times, &series, t).to_degrees()).unwrap();
        }
        log.push('\n');
    }
    let log_path = folder.join("controller.csv");
    std::fs::write(&log_path, log).unwrap();

    let mut frame_times = String::from("frame,time_s\n");
    for (k, t) in times.iter().enumerate() {
        writeln!(frame_times, "{k},{:.9}", CLOCK_START_S + t).unwrap();
    }
    let times_path = folder.join("frames.csv");
    std::fs::write(&times_path, frame_times).unwrap();
    (masks, log_path, times_path)
}

fn options(joints: &[String]) -> FramesImport {
    FramesImport {
        time_column: "time_s".into(),
        angle_unit: AngleUnit::Deg,
        joints: JointSelection { joints: joints.to_vec(), renames: vec![] },
        object_ids: None,
        max_skew_ns: 25_000_000,
        fps: None,
    }
}

fn one_run(masks: PathBuf, encoder: PathBuf, frame_times: PathBuf) -> RunList {
    RunList {
        robot: Some("gp8".into()),
        cycle_length: None,
        runs: vec![RunSpec {
            id: "imported".into(),
            source: Source::Frames { masks, encoder, frame_times: Some(frame_times), camera_start_s: None },
            label: Label::Nominal(Split::Holdout),
            cycles: 1,
            range: None,
        }],
    }
}

#[test]
fn a_sam_track_folder_and_a_250_hz_log_import_to_the_source_run() {
    let folder = tempfile::tempdir().unwrap();
    let source = source_dataset(&folder.path().join("source"));
    let (masks, log, times) = export(&source, folder.path(), None);
    let out = folder.path().join("imported");
    let joints = source.info().joints.clone();
    let report = import_frames(&one_run(masks, log, times), &options(&joints), &out, |_| {}).unwrap();
    assert_eq!(report.left_out(), 0);

    let imported = Dataset::open(&out).unwrap();
    let (run, original) = (&imported.runs()[0], &source.runs()[0]);
    assert_eq!(imported.info().joints, joints, "joints matched by name, in the chosen order");
    assert_eq!(run.info().kind, RunKind::Nominal { split: Split::Holdout });
    assert_eq!(run.len(), original.len());
    assert_eq!(run.load_masks().unwrap(), original.load_masks().unwrap(), "masks bit for bit");
    assert!((imported.info().fps - 30.0).abs() < 0.01, "measured {}", imported.info().fps);
    for (k, (a, b)) in run.times().iter().zip(original.times()).enumerate() {
        assert!((a - (b - original.times()[0])).abs() < 2e-9, "frame {k}: time {a} against {b}");
    }
    // The log is the frames' motion sampled at 250 Hz; interpolating it back at a frame
    // errs by at most (4 ms / 2) times the change of slope at that frame.
    let dt = 1.0 / 30.0;
    for j in 0..joints.len() {
        let truth: Vec<f64> = original.reported().joint(j).collect();
        let got: Vec<f64> = run.reported().joint(j).collect();
        for k in 1..truth.len() - 1 {
            let kink = ((truth[k + 1] - truth[k]) - (truth[k] - truth[k - 1])).abs() / dt;
            let bound = 0.002 * kink + 1e-8;
            assert!(
                (got[k] - truth[k]).abs() <= bound,
                "joint {j} frame {k}: {} against {} (bound {bound})",
                got[k],
                truth[k]
            );
        }
    }
    let report_file = std::fs::read_to_string(out.join(vistr_import::REPORT_FILE)).unwrap();
    assert!(report_file.contains("\"left_out\": []"), "{report_file}");
}

#[test]
fn frames_in_a_gap_of_the_log_are_left_out_and_reported_not_invented() {
    let folder = tempfile::tempdir().unwrap();
    let source = source_dataset(&folder.path().join("source"));
    let (masks, log, times) = export(&source, folder.path(), Some((1.0, 1.2)));
    let out = folder.path().join("imported");
    let report = import_frames(&one_run(masks, log, times), &options(&[]), &out, |_| {}).unwrap();
    let original = source.runs()[0].times();
    // The log's sample times around the gap, as `export` wrote them.
    let first = original[0] - 0.02;
    let samples: Vec<f64> =
        (0..20_000).map(|s| first + s as f64 / CONTROLLER_HZ).filter(|t| !(1.0 <= *t && *t < 1.2)).collect();
    let expected: Vec<String> = (0..original.len())
        .filter(|&k| {
            let t = original[k];
            let before = samples.iter().rev().find(|&&s| s <= t).unwrap();
            let after = samples.iter().find(|&&s| s >= t).unwrap();
            t - before > 0.025 || after - t > 0.025
        })
        .map(|k| format!("{k:05}.png"))
        .collect();
    let left: Vec<&str> = report.runs[0].left_out.iter().map(|l| l.mask.as_str()).collect();
    assert!(!expected.is_empty());
    assert_eq!(left.len(), expected.len(), "{left:?} against {expected:?}");
    assert!(left.iter().zip(&expected).all(|(l, e)| l.ends_with(e.as_str())), "{left:?} against {expected:?}");
    assert!(report.runs[0].left_out[0].reason.contains("in a gap of the joint readings"));
    let imported = Dataset::open(&out).unwrap();
    assert_eq!(imported.runs()[0].len(), original.len() - left.len());
    let default_order: Vec<String> = source.info().joints.iter().rev().cloned().collect();
    assert_eq!(imported.info().joints, default_order, "without --joints: the log's own order");
}

#[test]
fn a_mask_without_a_time_is_named() {
    let folder = tempfile::tempdir().unwrap();
    let source = source_dataset(&folder.path().join("source"));
    let (masks, log, times) = export(&source, folder.path(), None);
    let text = std::fs::read_to_string(&times).unwrap();
    let kept: Vec<&str> = text.lines().collect();
    std::fs::write(&times, kept[..kept.len() - 1].join("\n") + "\n").unwrap();
    let last = source.runs()[0].len() - 1;
    let out = folder.path().join("imported");
    let error = import_frames(&one_run(masks, log, times), &options(&[]), &out, |_| {}).unwrap_err().to_string();
    assert!(error.contains(&format!("sam-track/{last:05}.png")) && error.contains("no time for this mask"), "{error}");
    assert!(!out.exists(), "nothing is written on a refusal");
}

#[test]
fn a_log_with_a_bad_cell_names_its_line_and_column() {
    let folder = tempfile::tempdir().unwrap();
    let source = source_dataset(&folder.path().join("source"));
    let (masks, log, times) = export(&source, folder.path(), None);
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut fields: Vec<&str> = lines[7].split(',').collect();
    fields[2] = "x";
    lines[7] = fields.join(",");
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let error = import_frames(&one_run(masks, log, times), &options(&[]), &folder.path().join("out"), |_| {})
        .unwrap_err()
        .to_string();
    assert!(error.contains("controller.csv:8") && error.contains("is not a finite number"), "{error}");
}

#[test]
fn sam_track_palette_masks_are_read_by_object_id() {
    let folder = tempfile::tempdir().unwrap();
    let mut config = SimConfig::preset(Preset::Small);
    config.runs = vec![SimRun::nominal("nominal-00", 1, vistr_sim::Split::Fit)];
    config.masks.labels = vistr_sim::MaskLabels::Palette;
    let root = folder.path().join("source");
    simulate(config, 11, &root, |_| {}).unwrap();
    let source = Dataset::open(&root).unwrap();
    let ids = source.info().object_ids.clone().expect("the simulator's palette masks name the robot's ids");
    let (masks, log, times) = export(&source, folder.path(), None);

    // With the robot's ids: the source's robot masks exactly (robot and gripper, no workpiece).
    let mut with_ids = options(&[]);
    with_ids.object_ids = Some(ids.clone());
    let out = folder.path().join("by-id");
    import_frames(&one_run(masks.clone(), log.clone(), times.clone()), &with_ids, &out, |_| {}).unwrap();
    let imported = Dataset::open(&out).unwrap();
    assert_eq!(imported.info().object_ids.as_ref(), Some(&ids), "the ids are stored in the manifest");
    let robot = source.runs()[0].load_masks().unwrap();
    assert!(imported.runs()[0].load_masks().unwrap() == robot, "masks by id equal the source's robot masks");

    // Without ids every label is foreground: the workpiece joins the robot.
    let out = folder.path().join("any-label");
    import_frames(&one_run(masks, log, times), &options(&[]), &out, |_| {}).unwrap();
    let merged = Dataset::open(&out).unwrap().runs()[0].load_masks().unwrap();
    let extra: usize = merged.iter().zip(&robot).map(|(m, r)| m.count_ones() - r.count_ones()).sum();
    assert!(extra > 0 && merged.iter().zip(&robot).all(|(m, r)| m.count_ones() >= r.count_ones()), "extra {extra}");
}
