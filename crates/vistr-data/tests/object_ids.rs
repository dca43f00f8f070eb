//! The manifest's `object_ids` against labelled masks written by an independent writer
//! (`fixtures/make_fixtures.py`, `fixtures/labels/`): every reader and the cache honour them.

use std::path::{Path, PathBuf};

use vistr_data::{
    CacheLocation, CacheState, Dataset, DatasetInfo, DatasetWriter, Frame, LabelMask, ObjectIds, OpenOptions, RunInfo,
    RunKind, Split, decode_mask_png, decode_mask_png_labels, manifest_json, parse_manifest,
};

fn labels_fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/labels")
}

fn expected() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(labels_fixture().join("expected.json")).unwrap()).unwrap()
}

fn areas(expected: &serde_json::Value, key: &str, run: &str) -> Vec<usize> {
    expected[key][run].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Rewrites a dataset's manifest with other object ids.
fn set_object_ids(root: &Path, ids: Option<ObjectIds>) {
    let path = root.join("dataset.json");
    let mut manifest = parse_manifest(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
    manifest.info.object_ids = ids;
    std::fs::write(&path, manifest_json(&manifest)).unwrap();
}

#[test]
fn every_labelled_flavour_is_read_by_its_ids() {
    // Palette (4, 8 bits), gray (2, 8, 16 bits) and gray with alpha; 16-bit labels whose low
    // byte is an id (257, 259) are not the robot.
    let dataset = Dataset::load(labels_fixture(), &OpenOptions { cache: CacheLocation::Off }).unwrap();
    let expected = expected();
    let ids = dataset.info().object_ids.clone().expect("the fixture sets object_ids");
    assert_eq!(ids.as_slice(), &[1, 3]);
    assert_eq!(dataset.runs().len(), 6);
    let (h, w) = (dataset.info().height, dataset.info().width);
    for run in dataset.runs() {
        assert_eq!(run.object_ids(), Some(&ids));
        let streamed: Vec<usize> = run.masks().map(|m| m.unwrap().count_ones()).collect();
        assert_eq!(streamed, areas(&expected, "robot", run.id()), "run {}", run.id());
        let one_by_one: Vec<usize> = (0..run.len()).map(|k| run.mask(k).unwrap().count_ones()).collect();
        assert_eq!(one_by_one, streamed, "run {}", run.id());
        // Without ids every object is foreground: the workpiece and the others too.
        let nonzero: Vec<usize> = run
            .mask_files()
            .iter()
            .map(|f| decode_mask_png(&f.path, &std::fs::read(&f.path).unwrap(), h, w).unwrap().count_ones())
            .collect();
        assert_eq!(nonzero, areas(&expected, "nonzero", run.id()), "run {}", run.id());
        let workpiece = ObjectIds::new([2]).unwrap();
        let counted: Vec<usize> = run
            .mask_files()
            .iter()
            .map(|f| {
                let bytes = std::fs::read(&f.path).unwrap();
                decode_mask_png_labels(&f.path, &bytes, h, w, Some(&workpiece)).unwrap().count_ones()
            })
            .collect();
        assert_eq!(counted, areas(&expected, "workpiece", run.id()), "run {}", run.id());
    }
    assert!(dataset.verify_masks().is_empty());
}

#[test]
fn a_cache_written_under_other_ids_is_not_used() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("labels");
    copy_dir(&labels_fixture(), &root);
    let expected = expected();
    let read = |root: &Path| {
        let dataset = Dataset::load(root, &OpenOptions::default()).unwrap();
        let run = dataset.run("palette8").unwrap();
        let state = run.cache_state();
        let areas: Vec<usize> = run.masks().map(|m| m.unwrap().count_ones()).collect();
        (state, areas, dataset.run("palette8").unwrap().cache_state())
    };
    let robot = areas(&expected, "robot", "palette8");
    let nonzero = areas(&expected, "nonzero", "palette8");

    // Under ids: written, then fresh.
    assert_eq!(read(&root), (CacheState::Missing, robot.clone(), CacheState::Fresh));
    assert_eq!(read(&root), (CacheState::Fresh, robot.clone(), CacheState::Fresh));
    // Without ids the same files give other masks: the cache is stale and rebuilt.
    set_object_ids(&root, None);
    assert_eq!(read(&root), (CacheState::Stale, nonzero.clone(), CacheState::Fresh));
    // And the other way round, and under yet other ids.
    set_object_ids(&root, Some("1,3".parse().unwrap()));
    assert_eq!(read(&root), (CacheState::Stale, robot, CacheState::Fresh));
    set_object_ids(&root, Some("1".parse().unwrap()));
    let (state, _, _) = read(&root);
    assert_eq!(state, CacheState::Stale);
}

#[test]
fn labelled_masks_round_trip_through_the_writer() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("cell");
    let ids: ObjectIds = "1,3".parse().unwrap();
    let info = DatasetInfo {
        robot: "r".into(),
        joints: vec!["a".into()],
        angle_unit: vistr_data::AngleUnit::Rad,
        fps: 10.0,
        height: 5,
        width: 70,
        cycle_length: 3,
        object_ids: Some(ids.clone()),
    };
    let labels: Vec<LabelMask> =
        (0..3).map(|k| LabelMask::from_fn(5, 70, |r, c| ((r * 7 + c + k) % 5) as u8)).collect();
    let mut writer = DatasetWriter::create(&root, info.clone()).unwrap();
    let mut run = writer
        .run(RunInfo { id: "n".into(), kind: RunKind::Nominal { split: Split::Fit }, cycles: 1, fault: None })
        .unwrap();
    let frames: Vec<Frame<LabelMask>> = labels
        .iter()
        .enumerate()
        .map(|(k, l)| Frame { time_s: k as f64 / 10.0, reported: vec![0.1], truth: None, mask: l.clone() })
        .collect();
    run.write_frames(&frames).unwrap();
    run.finish().unwrap();
    writer.finish().unwrap();

    let dataset = Dataset::load(&root, &OpenOptions { cache: CacheLocation::Off }).unwrap();
    assert_eq!(dataset.info(), &info, "the writer writes object_ids back");
    let run = &dataset.runs()[0];
    for (k, mask) in run.masks().enumerate() {
        assert_eq!(mask.unwrap(), labels[k].foreground(Some(&ids)), "frame {k}");
    }
    // The PNGs are SAM-Track's: 8-bit palette, index = label.
    let bytes = std::fs::read(&run.mask_files()[0].path).unwrap();
    let decoded = decode_mask_png(&run.mask_files()[0].path, &bytes, 5, 70).unwrap();
    assert_eq!(decoded, labels[0].foreground(None));
    let text = std::fs::read_to_string(root.join("dataset.json")).unwrap();
    assert!(text.contains("\"object_ids\": [\n    1,\n    3\n  ]"), "{text}");
}
