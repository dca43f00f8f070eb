//! The optional `fault` key of a run entry: parsed, written back, checked against the run, and
//! refused with the field named when it is malformed.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use vistr_data::{
    AngleUnit, CacheLocation, Dataset, DatasetInfo, DatasetWriter, Fault, FaultKind, Frame, FrameGap, Mask,
    OpenOptions, RunInfo, RunKind, Split, TrackerLossMode, manifest_json, parse_manifest,
};

fn manifest_with(faults: &[Value]) -> String {
    let runs: Vec<Value> = faults
        .iter()
        .enumerate()
        .map(|(i, fault)| json!({"id": format!("run-{i}"), "kind": "nominal", "split": "holdout", "cycles": 1, "fault": fault}))
        .collect();
    json!({
        "format": "vistr-dataset", "version": 1, "robot": "arm", "joints": ["a", "b"], "angle_unit": "deg",
        "fps": 30.0, "height": 4, "width": 8, "cycle_length": 10, "runs": runs,
    })
    .to_string()
}

fn errors_of(faults: &[Value]) -> Vec<String> {
    match parse_manifest(Path::new("d/dataset.json"), &manifest_with(faults)) {
        Ok(_) => Vec::new(),
        Err(errors) => errors.iter().map(ToString::to_string).collect(),
    }
}

#[test]
fn every_fault_type_parses_and_survives_a_write() {
    let faults = [
        json!({"type": "bump", "onset_frame": 9, "end_frame": 40, "shift_px": [2, 2], "rotation_deg": 0}),
        json!({"type": "occlusion", "onset_frame": 3, "end_frame": 7, "occluder": {"shape": "box"}}),
        json!({"type": "tracker_loss", "onset_frame": 0, "end_frame": 1, "mode": "garbage"}),
        json!({"type": "dropped_frames", "onset_frame": 5, "end_frame": 12, "gaps": [[4, 3], [10, 60]]}),
        Value::Null,
    ];
    let manifest = parse_manifest(Path::new("dataset.json"), &manifest_with(&faults)).unwrap();
    let kinds: Vec<Option<&FaultKind>> = manifest.runs.iter().map(|r| r.fault().map(|f| &f.kind)).collect();
    assert_eq!(
        kinds,
        [
            Some(&FaultKind::Bump),
            Some(&FaultKind::Occlusion),
            Some(&FaultKind::TrackerLoss { mode: TrackerLossMode::Garbage }),
            Some(&FaultKind::DroppedFrames {
                gaps: vec![FrameGap { after_frame: 4, missing: 3 }, FrameGap { after_frame: 10, missing: 60 }]
            }),
            None,
        ]
    );
    let bump = manifest.runs[0].fault().unwrap();
    assert_eq!((bump.onset_frame, bump.end_frame), (9, 40));
    assert!(bump.contains(9) && bump.contains(39) && !bump.contains(40) && !bump.contains(8));
    assert_eq!(bump.extra["shift_px"], json!([2, 2]));
    assert_eq!(manifest.runs[1].fault().unwrap().extra["occluder"]["shape"], "box");
    // A fault makes a run unfit for fitting, whatever its split says.
    assert!(manifest.runs.iter().all(|r| !r.is_fit()));

    let text = manifest_json(&manifest);
    let again = parse_manifest(Path::new("dataset.json"), &text).unwrap();
    assert_eq!(again, manifest);
    // Older readers see an extra key they ignore; the format of the rest is unchanged.
    let value: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(value["runs"][3]["fault"]["gaps"], json!([[4, 3], [10, 60]]));
    assert!(value["runs"][4].get("fault").is_none());
}

#[test]
fn malformed_faults_are_refused_naming_the_field() {
    let cases = [
        (
            json!({"type": "smoke", "onset_frame": 1, "end_frame": 2}),
            "field `runs[0].fault.type`: unknown fault type \"smoke\"",
        ),
        (json!({"type": "bump", "end_frame": 2}), "field `runs[0].fault.onset_frame`: required key is missing"),
        (json!({"type": "bump", "onset_frame": 5, "end_frame": 5}), "field `runs[0].fault.end_frame`: end frame 5"),
        (json!({"type": "bump", "onset_frame": -1, "end_frame": 5}), "field `runs[0].fault.onset_frame`"),
        (json!({"type": "tracker_loss", "onset_frame": 1, "end_frame": 2}), "field `runs[0].fault.mode`: required key"),
        (
            json!({"type": "tracker_loss", "onset_frame": 1, "end_frame": 2, "mode": "black"}),
            "field `runs[0].fault.mode`",
        ),
        (json!({"type": "dropped_frames", "onset_frame": 1, "end_frame": 2}), "field `runs[0].fault.gaps`"),
        (
            json!({"type": "dropped_frames", "onset_frame": 1, "end_frame": 9, "gaps": [[0, 2], [3, 0]]}),
            "field `runs[0].fault.gaps[1]`: expected [after_frame, missing]",
        ),
        (
            json!({"type": "dropped_frames", "onset_frame": 1, "end_frame": 9, "gaps": [[5, 2], [5, 1]]}),
            "field `runs[0].fault.gaps[1]`: gaps must be in increasing order",
        ),
        (json!("bump"), "field `runs[0].fault`: expected an object"),
    ];
    for (fault, expected) in cases {
        let errors = errors_of(std::slice::from_ref(&fault));
        assert!(
            errors.iter().any(|e| e.starts_with("d/dataset.json: ") && e.contains(expected)),
            "{fault}: expected {expected:?}, got {errors:#?}"
        );
    }
}

fn info() -> DatasetInfo {
    DatasetInfo {
        robot: "arm".into(),
        joints: vec!["a".into(), "b".into()],
        angle_unit: AngleUnit::Rad,
        fps: 30.0,
        height: 4,
        width: 8,
        cycle_length: 10,
        object_ids: None,
    }
}

fn frames(n: usize) -> Vec<Frame> {
    (0..n)
        .map(|k| Frame {
            time_s: k as f64 / 30.0,
            reported: vec![0.0, k as f64],
            truth: None,
            mask: Mask::from_fn(4, 8, |r, c| r == k % 4 && c > 2),
        })
        .collect()
}

fn fault(kind: FaultKind, onset_frame: usize, end_frame: usize) -> Fault {
    Fault { kind, onset_frame, end_frame, extra: serde_json::Map::new() }
}

fn write_one(root: &Path, fault: Fault, n: usize) -> vistr_data::Result<PathBuf> {
    let mut writer = DatasetWriter::create(root, info())?;
    let mut run = writer.run(RunInfo {
        id: "f".into(),
        kind: RunKind::Nominal { split: Split::Holdout },
        cycles: 1,
        fault: Some(fault),
    })?;
    run.write_frames(&frames(n))?;
    run.finish()?;
    writer.finish()
}

#[test]
fn the_writer_writes_the_fault_and_refuses_one_outside_the_run() {
    let folder = tempfile::tempdir().unwrap();
    let mut bump = fault(FaultKind::Bump, 3, 10);
    bump.extra.insert("shift_px".into(), json!([4, 4]));
    let root = write_one(&folder.path().join("ok"), bump.clone(), 10).unwrap();
    let dataset = Dataset::load(&root, &OpenOptions { cache: CacheLocation::Off }).unwrap();
    assert_eq!(dataset.run("f").unwrap().info().fault(), Some(&bump));
    assert_eq!(dataset.fit_runs().count(), 0);

    for (fault, expected) in [
        (fault(FaultKind::Bump, 10, 11), "fault.onset_frame: onset frame 10 is outside run \"f\""),
        (fault(FaultKind::Occlusion, 2, 11), "fault.end_frame: end frame 11 (exclusive) is past the end"),
        (
            fault(FaultKind::DroppedFrames { gaps: vec![FrameGap { after_frame: 9, missing: 2 }] }, 2, 3),
            "fault.gaps[0]: a gap after frame 9 needs a recorded frame after it",
        ),
    ] {
        let target = folder.path().join("bad");
        let error = write_one(&target, fault, 10).unwrap_err().to_string();
        assert!(error.contains(expected), "{error}");
        assert!(!target.exists());
    }
}

#[test]
fn the_reader_refuses_a_fault_outside_its_run_naming_the_field() {
    let folder = tempfile::tempdir().unwrap();
    let root = write_one(&folder.path().join("ds"), fault(FaultKind::Bump, 3, 10), 10).unwrap();
    let manifest = root.join("dataset.json");
    let text = std::fs::read_to_string(&manifest).unwrap().replace("\"end_frame\": 10", "\"end_frame\": 12");
    std::fs::write(&manifest, text).unwrap();
    let errors = Dataset::load(&root, &OpenOptions { cache: CacheLocation::Off }).unwrap_err();
    let messages: Vec<String> = errors.iter().map(ToString::to_string).collect();
    assert!(
        messages.iter().any(|m| m.contains("dataset.json: field `runs[0].fault.end_frame`: end frame 12")),
        "{messages:#?}"
    );
}
