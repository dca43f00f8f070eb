//! What the watch tests share: a fitted cell and `vistr detect`'s report of one run.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// The attack run streamed: it alarms, so the alarm columns are exercised.
pub const RUN: &str = "injection-step-r1";

pub struct Fixture {
    _folder: tempfile::TempDir,
    pub data: PathBuf,
    pub model: PathBuf,
    /// `vistr detect`'s rows for RUN, keyed by frame (header removed).
    pub offline: BTreeMap<u64, String>,
    pub header: String,
}

pub fn vistr(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_vistr")).args(args).output().expect("vistr runs");
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8(output.stdout).unwrap(),
        String::from_utf8(output.stderr).unwrap(),
    )
}

/// The small preset, the default detector (calibrated threshold, for speed), and the
/// offline report of RUN: made once for every test.
pub fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let folder = tempfile::tempdir().unwrap();
        let data = folder.path().join("cell");
        let model = folder.path().join("cell.vmodel");
        let (code, _, stderr) =
            vistr(&["simulate", "--preset", "small", "--seed", "7", "--out", data.to_str().unwrap()]);
        assert_eq!(code, 0, "{stderr}");
        let (code, _, stderr) = vistr(&[
            "fit",
            "--data",
            data.to_str().unwrap(),
            "--out",
            model.to_str().unwrap(),
            "--threshold",
            "calibrated",
        ]);
        assert_eq!(code, 0, "{stderr}");
        let csv = folder.path().join("offline.csv");
        let (code, _, stderr) = vistr(&[
            "detect",
            "--model",
            model.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--run",
            RUN,
            "--out",
            csv.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{stderr}");
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap().to_string();
        let offline = lines.map(|l| (frame_of(l, 1), l.to_string())).collect();
        Fixture { _folder: folder, data, model, offline, header }
    })
}

/// The frame column (`column`, 0-based) of a CSV row without quoted fields.
pub fn frame_of(row: &str, column: usize) -> u64 {
    row.split(',').nth(column).unwrap().parse().unwrap()
}
