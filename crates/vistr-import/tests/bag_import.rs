//! `import_bags` on the committed fixture bags (written by `fixtures/bags/make_bags.py` with the
//! independent `rosbags` and `mcap` Python writers) against the simulated dataset they were
//! made from: every storage, compression and byte order imports to the same run.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;
use vistr_data::{Dataset, Run, Split};
use vistr_import::{BagImport, Clock, JointSelection, Label, MaskSource, RunList, RunSpec, Source, import_bags};
use vistr_sim::{SimConfig, simulate};

const STALE: &str = "if the simulator changed, rerun `python3 fixtures/bags/make_bags.py` and commit the bags";

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bags")
}

fn expected() -> &'static Value {
    static EXPECTED: OnceLock<Value> = OnceLock::new();
    EXPECTED.get_or_init(|| {
        serde_json::from_str(&std::fs::read_to_string(fixtures().join("expected.json")).unwrap()).unwrap()
    })
}

/// The dataset the bags were made from, simulated again (the simulator is deterministic).
fn source() -> &'static Dataset {
    static SOURCE: OnceLock<(tempfile::TempDir, Dataset)> = OnceLock::new();
    &SOURCE
        .get_or_init(|| {
            let folder = tempfile::tempdir().unwrap();
            let config = SimConfig::load(&fixtures().join("sim.json")).unwrap();
            let seed = expected()["source"]["seed"].as_u64().unwrap();
            simulate(config, seed, &folder.path().join("source"), |_| {}).unwrap();
            let dataset = Dataset::open(folder.path().join("source")).unwrap();
            (folder, dataset)
        })
        .1
}

fn options(mask_topic: &str) -> BagImport {
    BagImport {
        joint_topic: "/joint_states".into(),
        masks: MaskSource::Topic(mask_topic.into()),
        joints: JointSelection { joints: source().info().joints.clone(), renames: vec![] },
        object_ids: None,
        max_skew_ns: 25_000_000,
        clock: Clock::Header,
        fps: None,
    }
}

fn one_bag(bag: &Path, id: &str) -> RunList {
    RunList {
        robot: None,
        cycle_length: None,
        runs: vec![RunSpec {
            id: id.into(),
            source: Source::Bag(bag.to_path_buf()),
            label: Label::Nominal(Split::Fit),
            cycles: 1,
            range: None,
        }],
    }
}

/// The imported run equals the source run: the same frames, times and masks bit for bit, and
/// angles within the interpolation's error (the bags' 250 Hz readings are the frames' motion
/// interpolated linearly, so reading them back at a frame errs by at most half the 4 ms
/// reading interval times the change of slope there).
fn assert_same_run(imported: &Run, original: &Run, what: &str) {
    assert_eq!(imported.len(), original.len(), "{what}: frames ({STALE})");
    let t0 = original.times()[0];
    for (k, (a, b)) in imported.times().iter().zip(original.times()).enumerate() {
        assert!((a - (b - t0)).abs() < 2e-9, "{what}: frame {k} at {a} s, the source's at {} s", b - t0);
    }
    assert!(imported.load_masks().unwrap() == original.load_masks().unwrap(), "{what}: masks differ ({STALE})");
    let dt = 1.0 / 30.0;
    for j in 0..original.reported().joints() {
        let truth: Vec<f64> = original.reported().joint(j).collect();
        let got: Vec<f64> = imported.reported().joint(j).collect();
        for k in 1..truth.len() - 1 {
            let kink = ((truth[k + 1] - truth[k]) - (truth[k] - truth[k - 1])).abs() / dt;
            let bound = 0.002 * kink + 1e-9;
            assert!((got[k] - truth[k]).abs() <= bound, "{what}: joint {j} frame {k}: {} against {}", got[k], truth[k]);
        }
    }
}

#[test]
fn every_storage_compression_and_byte_order_imports_to_the_source_run() {
    let bags: Vec<&Value> = expected()["bags"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b["path"].as_str().unwrap().starts_with("formats/"))
        .collect();
    assert!(bags.len() >= 10, "the formats fixtures: {}", bags.len());
    let folder = tempfile::tempdir().unwrap();
    for (k, bag) in bags.iter().enumerate() {
        let path = fixtures().join(bag["path"].as_str().unwrap());
        let mask_topic = bag["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["name"].as_str().unwrap())
            .find(|n| n.contains("mask"))
            .unwrap();
        let out = folder.path().join(format!("imported-{k}"));
        let what = format!("{} ({mask_topic})", bag["path"]);
        import_bags(&one_bag(&path, "run"), &options(mask_topic), &out, |_| {})
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        let imported = Dataset::open(&out).unwrap();
        let original = source().run(bag["run"].as_str().unwrap()).unwrap();
        assert_same_run(&imported.runs()[0], original, &what);
    }
}

#[test]
fn a_bag_cut_by_time_ranges_gives_one_run_per_range() {
    let bag = fixtures().join("cell/holdout-0");
    let original = source().run("holdout-0").unwrap();
    let cut = original.times()[150] - original.times()[0] - 1e-4;
    let mut list = one_bag(&bag, "first");
    list.runs[0].range = Some((f64::NEG_INFINITY, cut));
    list.runs.push(RunSpec { id: "second".into(), range: Some((cut, f64::INFINITY)), ..list.runs[0].clone() });
    let folder = tempfile::tempdir().unwrap();
    import_bags(&list, &options("/tracker/mask/compressed"), &folder.path().join("cut"), |_| {}).unwrap();
    let imported = Dataset::open(folder.path().join("cut")).unwrap();
    let (first, second) = (&imported.runs()[0], &imported.runs()[1]);
    assert_eq!((first.len(), second.len()), (150, original.len() - 150));
    let masks = original.load_masks().unwrap();
    assert!(first.load_masks().unwrap()[..] == masks[..150] && second.load_masks().unwrap()[..] == masks[150..]);
    assert!(second.times()[0].abs() < 1e-12, "a run's times start at its first frame");
}

#[test]
fn renamed_joints_are_refused_naming_them_and_imported_with_a_mapping() {
    let bag = fixtures().join("bad/renamed-joints");
    let folder = tempfile::tempdir().unwrap();
    let error =
        import_bags(&one_bag(&bag, "run"), &options("/tracker/mask/compressed"), &folder.path().join("a"), |_| {})
            .unwrap_err()
            .to_string();
    assert!(error.contains("joint `s` is not in the readings") && error.contains("joint_1"), "{error}");
    assert!(error.contains("renamed-joints") && error.contains("/joint_states"), "{error}");
    assert!(!folder.path().join("a").exists());

    let names: Vec<String> = expected()["bad"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["path"] == "bad/renamed-joints")
        .unwrap()["joint_order"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap().to_string())
        .collect();
    let mut mapped = options("/tracker/mask/compressed");
    // The script renames the manifest's joints s, l, u, r, b, t to joint_1 ... joint_6.
    mapped.joints.renames =
        source().info().joints.iter().enumerate().map(|(k, j)| (format!("joint_{}", k + 1), j.clone())).collect();
    assert!(names.iter().all(|n| n.starts_with("joint_")), "{names:?}");
    import_bags(&one_bag(&bag, "run"), &mapped, &folder.path().join("b"), |_| {}).unwrap();
}

#[test]
fn bad_bags_are_refused_naming_the_bag_topic_and_message() {
    let folder = tempfile::tempdir().unwrap();
    let cases = [
        (
            "bad/unknown-mask-type",
            "/tracker/mask",
            vec!["unknown-mask-type", "/tracker/mask", "std_msgs/msg/UInt8MultiArray"],
        ),
        (
            "bad/name-count-mismatch",
            "/tracker/mask/compressed",
            vec!["name-count-mismatch", "/joint_states", "message", "names but"],
        ),
        ("cell/nominal-00", "/camera/mask", vec!["/camera/mask", "/tracker/mask/compressed"]),
        ("bad/truncated-mcap", "/tracker/mask/compressed", vec!["truncated-mcap.mcap"]),
        ("bad/truncated-db3", "/tracker/mask/compressed", vec!["truncated-db3.db3"]),
    ];
    for (k, (bag, topic, fragments)) in cases.into_iter().enumerate() {
        let out = folder.path().join(format!("out-{k}"));
        let error = import_bags(&one_bag(&fixtures().join(bag), "run"), &options(topic), &out, |_| {})
            .map(|_| ())
            .unwrap_err()
            .to_string();
        for fragment in fragments {
            assert!(error.contains(fragment), "{bag}: `{fragment}` not in: {error}");
        }
        assert!(!out.exists(), "{bag}: nothing written");
    }
}
