//! `vistr check` as a user runs it: exit codes and messages.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn check(root: &Path) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_vistr"))
        .args(["check", "--no-cache", "--data"])
        .arg(root)
        .output()
        .expect("vistr runs");
    (
        output.status.code().expect("an exit code"),
        String::from_utf8(output.stdout).unwrap(),
        String::from_utf8(output.stderr).unwrap(),
    )
}

#[test]
fn a_sound_dataset_exits_0_with_its_summary() {
    let (code, stdout, stderr) = check(&fixtures().join("tiny"));
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("robot       yaskawa-gp8"), "{stdout}");
    assert!(stdout.contains("5: 2 nominal fit, 1 nominal holdout, 2 attack (1 replay, 1 injection)"), "{stdout}");
    assert!(stdout.contains("frames      96 (3.2 s)"), "{stdout}");
    assert!(stdout.contains("30 fps"), "{stdout}");
    assert!(stdout.ends_with("ok: no problems found\n"), "{stdout}");
}

#[test]
fn every_broken_dataset_exits_1_naming_the_file() {
    let broken = fixtures().join("broken");
    let cases: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(broken.join("expected.json")).unwrap()).unwrap();
    for (name, message) in cases.as_object().unwrap() {
        let root = broken.join(name);
        let (code, _, stderr) = check(&root);
        assert_eq!(code, 1, "case {name}: {stderr}");
        let line = stderr.lines().find(|l| l.contains(message.as_str().unwrap())).unwrap_or_else(|| {
            panic!("case {name}: no line contains {message} in\n{stderr}");
        });
        assert!(line.starts_with(&format!("error: {}", root.display())), "case {name}: {line}");
        assert!(stderr.ends_with(&format!("found in {}\n", root.display())), "case {name}: {stderr}");
    }
}

#[test]
fn a_missing_folder_is_a_clear_error() {
    let (code, _, stderr) = check(Path::new("/no/such/dataset"));
    assert_eq!(code, 1);
    assert!(stderr.starts_with("error: /no/such/dataset/dataset.json: No such file or directory"), "{stderr}");
}

#[test]
fn every_error_is_listed_not_only_the_first() {
    let folder = tempfile::tempdir().unwrap();
    let root = folder.path().join("d");
    copy_dir(&fixtures().join("tiny"), &root);
    std::fs::remove_file(root.join("runs/nominal-01/masks/000004.png")).unwrap();
    std::fs::write(root.join("runs/holdout-0/masks/000003.png"), b"garbage").unwrap();
    let (code, _, stderr) = check(&root);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("nominal-01/masks/000005.png: a gap in the mask numbering: frame 4 has no mask"),
        "the first mask after the gap is named: {stderr}"
    );
    assert!(stderr.contains("1 problem found"), "the listing error stops at the run level: {stderr}");
    // Fix the listing error: now the unreadable PNG is found while decoding.
    std::fs::copy(root.join("runs/nominal-01/masks/000003.png"), root.join("runs/nominal-01/masks/000004.png"))
        .unwrap();
    let (code, _, stderr) = check(&root);
    assert_eq!(code, 1);
    assert!(stderr.contains("holdout-0/masks/000003.png: not a readable PNG"), "{stderr}");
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
