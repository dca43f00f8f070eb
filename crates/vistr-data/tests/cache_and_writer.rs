//! The packed cache (fresh, stale, damaged) and the writer (round trip, atomicity).

use std::path::Path;

use vistr_data::{
    AngleUnit, Attack, AttackKind, CacheLocation, CacheState, Dataset, DatasetInfo, DatasetWriter, Frame, Mask,
    OpenOptions, RunInfo, RunKind, Split, encode_mask_png,
};

fn info() -> DatasetInfo {
    DatasetInfo {
        robot: "test-arm".into(),
        joints: vec!["a".into(), "b".into(), "c".into()],
        angle_unit: AngleUnit::Deg,
        fps: 30.0,
        height: 9,
        width: 70,
        cycle_length: 5,
        object_ids: None,
    }
}

fn frame(k: usize, truth: bool) -> Frame {
    let reported = vec![0.01 * k as f64, -1.2345678901234567, 3.0];
    Frame {
        time_s: k as f64 / 30.0,
        truth: truth.then(|| reported.iter().map(|a| a + 0.001).collect()),
        reported,
        mask: Mask::from_fn(9, 70, |r, c| (r + c + k).is_multiple_of(4) || c == 69),
    }
}

fn write(root: &Path) {
    let mut writer = DatasetWriter::create(root, info()).unwrap();
    let mut run = writer
        .run(RunInfo { id: "n0".into(), kind: RunKind::Nominal { split: Split::Fit }, cycles: 2, fault: None })
        .unwrap();
    let frames: Vec<Frame> = (0..10).map(|k| frame(k, false)).collect();
    run.write_frames(&frames[..4]).unwrap();
    run.write_frames(&frames[4..]).unwrap();
    run.finish().unwrap();
    let attack = Attack { kind: AttackKind::Replay, severity_cm: Some(1.0), onset_frame: 5, extra: Default::default() };
    let mut run =
        writer.run(RunInfo { id: "a0".into(), kind: RunKind::Attack(attack), cycles: 2, fault: None }).unwrap();
    run.write_frames(&(0..10).map(|k| frame(k, true)).collect::<Vec<_>>()).unwrap();
    run.finish().unwrap();
    writer.finish().unwrap();
}

#[test]
fn writer_round_trip() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("out");
    write(&root);
    let dataset = Dataset::load(&root, &OpenOptions { cache: CacheLocation::Off }).unwrap();
    assert_eq!(dataset.info(), &info());
    let run = dataset.run("a0").unwrap();
    assert_eq!(run.info().attack().unwrap().onset_frame, 5);
    for (k, mask) in run.masks().enumerate() {
        let want = frame(k, true);
        assert_eq!(mask.unwrap(), want.mask);
        for (got, want) in run.reported().frame(k).iter().zip(&want.reported) {
            assert!((got - want).abs() <= 1e-15 * want.abs().max(1.0), "{got} vs {want}");
        }
        assert!((run.truth().unwrap().frame(k)[0] - want.truth.unwrap()[0]).abs() < 1e-15);
        assert!((run.times()[k] - want.time_s).abs() < 1e-15);
    }
    assert!(dataset.run("n0").unwrap().truth().is_none());
    assert!(std::fs::read_dir(folder.path()).unwrap().count() == 1, "no staging folder left behind");
}

#[test]
fn writer_never_overwrites_and_leaves_nothing_when_abandoned() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("out");
    write(&root);
    let error = DatasetWriter::create(&root, info()).unwrap_err().to_string();
    assert!(error.contains("already exists and is not empty"), "{error}");

    let abandoned = folder.path().join("abandoned");
    {
        let mut writer = DatasetWriter::create(&abandoned, info()).unwrap();
        let mut run = writer
            .run(RunInfo { id: "n0".into(), kind: RunKind::Nominal { split: Split::Fit }, cycles: 1, fault: None })
            .unwrap();
        run.write_frames(&[frame(0, false)]).unwrap();
        // Dropped without finish, as on an error or a crash.
    }
    assert!(!abandoned.exists());
    let names: Vec<_> = std::fs::read_dir(folder.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("out")], "the staging folder is removed");
}

#[test]
fn writer_refuses_frames_that_do_not_fit() {
    let folder = tempfile::tempdir().unwrap();
    let mut writer = DatasetWriter::create(folder.path().join("out"), info()).unwrap();
    let mut run = writer
        .run(RunInfo { id: "n0".into(), kind: RunKind::Nominal { split: Split::Fit }, cycles: 1, fault: None })
        .unwrap();
    let mut bad = frame(0, false);
    bad.reported[1] = f64::NAN;
    let error = run.write_frames(&[bad]).unwrap_err().to_string();
    assert!(error.contains("frame 0: reported angles must be 3 finite values"), "{error}");
    let mut bad = frame(0, false);
    bad.mask = Mask::new(9, 71);
    assert!(run.write_frames(&[bad]).unwrap_err().to_string().contains("mask is 9 x 71, the dataset is 9 x 70"));
}

#[test]
fn cache_is_written_then_trusted_only_while_fresh() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("out");
    write(&root);
    let options = OpenOptions { cache: CacheLocation::BesideDataset };
    let dataset = Dataset::load(&root, &options).unwrap();
    let run = dataset.run("n0").unwrap();
    assert_eq!(run.cache_state(), CacheState::Missing);
    let stream = run.masks();
    assert!(!stream.from_cache());
    let first: Vec<Mask> = stream.map(Result::unwrap).collect();
    assert_eq!(run.cache_state(), CacheState::Fresh);
    assert!(run.masks().from_cache());
    assert_eq!(run.load_masks().unwrap(), first);

    // A source PNG changes: the cache goes stale and the new pixels are read.
    let changed = Mask::from_fn(9, 70, |r, _| r == 3);
    std::fs::write(root.join("runs/n0/masks/000002.png"), encode_mask_png(&changed)).unwrap();
    let dataset = Dataset::load(&root, &options).unwrap();
    let run = dataset.run("n0").unwrap();
    assert_eq!(run.cache_state(), CacheState::Stale);
    let second = run.load_masks().unwrap();
    assert_eq!(second[2], changed);
    assert_eq!(run.cache_state(), CacheState::Fresh, "rebuilt");

    // A damaged cache frame is detected by its checksum and the PNGs are read instead.
    let cache_file = root.join(".vistr-cache/n0.vmask");
    let mut bytes = std::fs::read(&cache_file).unwrap();
    let last = bytes.len() - 20;
    bytes[last] ^= 0xff;
    std::fs::write(&cache_file, bytes).unwrap();
    assert_eq!(run.load_masks().unwrap(), second);
}

#[test]
fn a_read_only_cache_folder_only_costs_speed() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("out");
    write(&root);
    // A file where the cache folder should be: the cache cannot be written.
    let blocked = folder.path().join("blocked");
    std::fs::write(&blocked, b"not a folder").unwrap();
    let dataset = Dataset::load(&root, &OpenOptions { cache: CacheLocation::Folder(blocked) }).unwrap();
    assert_eq!(dataset.run("n0").unwrap().load_masks().unwrap().len(), 10);
}
