//! The reader against datasets written by an independent writer
//! (`fixtures/make_fixtures.py`): the valid `tiny` dataset and one broken
//! dataset per refusal of the format.

use std::path::{Path, PathBuf};

use vistr_data::{AttackKind, CacheLocation, DataError, Dataset, OpenOptions, RunKind, Split};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn open_tiny() -> Dataset {
    // The fixtures are committed: never write a cache into them.
    Dataset::load(fixtures().join("tiny"), &OpenOptions { cache: CacheLocation::Off }).unwrap()
}

#[test]
fn tiny_dataset_reads_as_written() {
    let dataset = open_tiny();
    let info = dataset.info();
    assert_eq!(info.robot, "yaskawa-gp8");
    assert_eq!(info.joint_count(), 6);
    assert_eq!((info.height, info.width, info.cycle_length), (24, 32, 12));
    let ids: Vec<&str> = dataset.runs().iter().map(|r| r.id()).collect();
    assert_eq!(ids, ["nominal-00", "nominal-01", "holdout-0", "attack-0", "injection-0"]);
    assert_eq!(dataset.fit_runs().count(), 2, "a nominal run without `split` is a fit run");
    assert_eq!(dataset.run("holdout-0").unwrap().info().kind, RunKind::Nominal { split: Split::Holdout });

    let attack = dataset.run("attack-0").unwrap().info().attack().unwrap().clone();
    assert_eq!(attack.kind, AttackKind::Replay);
    assert_eq!(attack.severity_cm, Some(0.5));
    assert_eq!(attack.onset_frame, 12);
    assert_eq!(attack.extra["note"], "kept", "unknown attack keys are kept");
    assert!(dataset.run("attack-0").unwrap().truth().is_some());
    assert!(dataset.run("nominal-00").unwrap().truth().is_none());

    let expected = read_json(&fixtures().join("tiny/expected.json"));
    let degrees: Vec<f64> =
        expected["nominal-00-frame0-rad"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    for (got, want) in dataset.run("nominal-00").unwrap().reported().frame(0).iter().zip(&degrees) {
        assert!((got - want).abs() < 1e-12, "angles are converted to radians: {got} vs {want}");
    }
}

#[test]
fn every_png_flavour_decodes_to_the_written_pixels() {
    // 1-bit gray with SAM-Track names, 8-bit gray, palette, RGB/RGBA, 16-bit gray.
    let dataset = open_tiny();
    let expected = read_json(&fixtures().join("tiny/expected.json"));
    for run in dataset.runs() {
        let areas: Vec<usize> = run.masks().map(|m| m.unwrap().count_ones()).collect();
        let want: Vec<usize> =
            expected["areas"][run.id()].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        assert_eq!(areas, want, "run {}", run.id());
    }
}

fn all_errors(root: &Path) -> Vec<DataError> {
    match Dataset::load(root, &OpenOptions { cache: CacheLocation::Off }) {
        Ok(dataset) => dataset.verify_masks(),
        Err(errors) => errors,
    }
}

#[test]
fn every_broken_dataset_is_refused_naming_the_culprit() {
    let broken = fixtures().join("broken");
    let cases = read_json(&broken.join("expected.json"));
    let cases = cases.as_object().unwrap();
    assert!(cases.len() >= 19, "one case per refusal");
    for (name, message) in cases {
        let root = broken.join(name);
        let errors = all_errors(&root);
        let message = message.as_str().unwrap();
        let messages: Vec<String> = errors.iter().map(ToString::to_string).collect();
        assert!(
            messages.iter().any(|m| m.contains(message) && m.starts_with(&root.display().to_string())),
            "case {name}: expected an error containing {message:?} under {}, got {messages:#?}",
            root.display()
        );
    }
}

#[test]
fn the_valid_runs_of_a_broken_dataset_do_not_hide_its_errors() {
    // Two runs, both broken differently: both are reported.
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("two-errors");
    copy_dir(&fixtures().join("tiny"), &root);
    std::fs::remove_file(root.join("runs/nominal-01/masks/000004.png")).unwrap();
    let encoder = root.join("runs/holdout-0/encoder.csv");
    let text = std::fs::read_to_string(&encoder).unwrap().replacen("\n3,", "\n3x,", 1);
    std::fs::write(&encoder, text).unwrap();
    let messages: Vec<String> = all_errors(&root).iter().map(ToString::to_string).collect();
    assert_eq!(messages.len(), 2, "{messages:#?}");
    assert!(
        messages
            .iter()
            .any(|m| m.contains("nominal-01/masks/000005.png: a gap in the mask numbering: frame 4 has no mask")),
        "{messages:#?}"
    );
    assert!(messages.iter().any(|m| m.contains("holdout-0/encoder.csv:5: column `frame`")));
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

#[test]
fn public_types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Dataset>();
    check::<vistr_data::Run>();
    check::<vistr_data::Mask>();
    check::<DataError>();
}
