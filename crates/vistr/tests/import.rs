//! `vistr import bag`: the committed fixture bags of a simulated cell (fixtures/bags/cell, one
//! bag per run, written by the independent `rosbags` writer) become a dataset that `vistr check`
//! accepts, and a detector fitted on it decides every frame as one fitted on the source dataset.

mod common;

use std::path::{Path, PathBuf};

use common::vistr;

fn bags() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bags")
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// The alarm column of `vistr detect` for one run, after fitting on `data`.
fn alarms(data: &Path, model: &Path, run: &str, csv: &Path) -> Vec<String> {
    let (code, _, stderr) = vistr(&["detect", "--model", s(model), "--data", s(data), "--run", run, "--out", s(csv)]);
    assert_eq!(code, 0, "{stderr}");
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == "alarm").unwrap();
    lines.map(|l| l.split(',').nth(column).unwrap().to_string()).collect()
}

#[test]
fn an_imported_cell_detects_as_its_source_dataset() {
    let folder = tempfile::tempdir().unwrap();
    let imported = folder.path().join("imported");
    let (code, stdout, stderr) = vistr(&[
        "import",
        "bag",
        "--runs",
        s(&bags().join("cell/runs.toml")),
        "--mask-topic",
        "/tracker/mask/compressed",
        "--joints",
        "s,l,u,r,b,t",
        "--out",
        s(&imported),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("replay-5cm-r1: 296 frames") && stdout.contains("12 runs"), "{stdout}");
    let (code, stdout, stderr) = vistr(&["check", "--data", s(&imported)]);
    assert_eq!(code, 0, "{stdout}{stderr}");

    let source = folder.path().join("source");
    let (code, _, stderr) =
        vistr(&["simulate", "--config", s(&bags().join("sim.json")), "--seed", "7", "--out", s(&source)]);
    assert_eq!(code, 0, "{stderr}");
    for data in [&source, &imported] {
        let model = data.with_extension("vmodel");
        let (code, _, stderr) = vistr(&["fit", "--data", s(data), "--out", s(&model), "--threshold", "calibrated"]);
        assert_eq!(code, 0, "{stderr}");
    }
    for run in ["replay-5cm-r1", "holdout-0"] {
        let from_source = alarms(&source, &source.with_extension("vmodel"), run, &folder.path().join("a.csv"));
        let from_bags = alarms(&imported, &imported.with_extension("vmodel"), run, &folder.path().join("b.csv"));
        assert_eq!(from_source, from_bags, "{run}: alarms differ frame by frame");
        let raised = from_bags.iter().filter(|a| *a == "1").count();
        match run {
            "holdout-0" => assert_eq!(raised, 0, "no alarm on the clean holdout"),
            _ => assert!(raised > from_bags.len() / 4, "the 5 cm replay alarms: {raised} of {}", from_bags.len()),
        }
    }
}

#[test]
fn an_import_that_cannot_be_trusted_is_refused_with_its_culprit() {
    let folder = tempfile::tempdir().unwrap();
    let out = folder.path().join("out");
    let renamed = bags().join("bad/renamed-joints");
    let mask = ["--mask-topic", "/tracker/mask/compressed"];
    let (code, _, stderr) = vistr(
        &[
            &["import", "bag", s(&renamed), "--kind", "nominal", "--cycles", "1", "--joints", "s,l", "--out", s(&out)]
                [..],
            &mask[..],
        ]
        .concat(),
    );
    assert_ne!(code, 0);
    assert!(stderr.contains("renamed-joints") && stderr.contains("joint `s` is not in the readings"), "{stderr}");
    // Labels are never guessed.
    let (code, _, stderr) =
        vistr(&[&["import", "bag", s(&bags().join("cell/nominal-00")), "--out", s(&out)][..], &mask[..]].concat());
    assert_ne!(code, 0);
    assert!(stderr.contains("--kind nominal"), "{stderr}");
    assert!(!out.exists(), "nothing written");
    // With the mapping, it imports.
    let (code, stdout, stderr) = vistr(
        &[
            &[
                "import",
                "bag",
                s(&renamed),
                "--kind",
                "nominal",
                "--cycles",
                "1",
                "--rename-joint",
                "joint_1=s",
                "--rename-joint",
                "joint_2=l",
            ][..],
            &["--joints", "s,l", "--out", s(&out)][..],
            &mask[..],
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("renamed-joints: 152 frames"), "{stdout}");
}
