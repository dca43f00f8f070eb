//! `vistr simulate` writes a dataset that `vistr check` accepts, and refuses
//! to overwrite one.

use std::process::Command;

fn vistr(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_vistr")).args(args).output().expect("vistr runs");
    (
        output.status.code().expect("an exit code"),
        String::from_utf8(output.stdout).unwrap(),
        String::from_utf8(output.stderr).unwrap(),
    )
}

#[test]
fn small_preset_simulates_and_checks() {
    let folder = tempfile::tempdir().unwrap();
    let out = folder.path().join("cell");
    let preview = folder.path().join("preview.png");
    let out_arg = out.to_str().unwrap();
    let (code, stdout, stderr) = vistr(&[
        "simulate",
        "--preset",
        "small",
        "--seed",
        "3",
        "--out",
        out_arg,
        "--preview",
        preview.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("wrote the preview sheet"), "{stdout}");
    assert!(preview.metadata().unwrap().len() > 1000);

    let (code, stdout, stderr) = vistr(&["check", "--no-cache", "--data", out_arg]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("masks       120 x 160 pixels"), "{stdout}");
    assert!(stdout.contains("nominal fit"), "{stdout}");

    let (code, _, stderr) = vistr(&["simulate", "--preset", "small", "--out", out_arg]);
    assert_eq!(code, 1);
    assert!(stderr.contains("already exists and is not empty"), "{stderr}");
}
