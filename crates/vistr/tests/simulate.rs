//! `vistr simulate` writes a dataset that `vistr check` accepts, and refuses
//! to overwrite one; `vistr fit`, `inspect` and `detect` run on it.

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
fn small_preset_simulates_checks_fits_and_detects() {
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

    fit_inspect_and_detect(folder.path(), out_arg);
}

/// The detector commands on the simulated cell, and their refusals.
fn fit_inspect_and_detect(folder: &std::path::Path, data: &str) {
    let model = folder.join("cell.vmodel");
    let model_arg = model.to_str().unwrap();
    // The paper's method, one flag away from the default.
    let paper = folder.join("paper.vmodel");
    let paper_arg = paper.to_str().unwrap();
    let (code, stdout, stderr) = vistr(&["fit", "--data", data, "--out", paper_arg, "--paper"]);
    assert_eq!(code, 0, "{stderr}");
    for expected in ["tensor regression: P = ", "out-of-fold RMSE", "MVGP", "threshold: g_t > ", "saved"] {
        assert!(stdout.contains(expected), "{expected:?} missing from\n{stdout}");
    }
    let (code, inspected, stderr) = vistr(&["inspect", paper_arg]);
    assert_eq!(code, 0, "{stderr}");
    assert!(inspected.contains("calibration:") && inspected.contains("cycles: nominal length"), "{inspected}");
    let (code, _, stderr) = vistr(&["fit", "--data", data, "--out", paper_arg, "--paper", "--cusum", "1"]);
    assert_eq!(code, 2, "--paper conflicts with a test of its own: {stderr}");

    // The default: phase-indexed residuals along the phase from vision, CUSUM.
    let (code, stdout, stderr) = vistr(&["fit", "--data", data, "--out", model_arg]);
    assert_eq!(code, 0, "{stderr}");
    for expected in ["phase-indexed Gaussian", "CUSUM", "threshold: |S|^2 > ", "phase: tracked from vision", "saved"] {
        assert!(stdout.contains(expected), "{expected:?} missing from\n{stdout}");
    }

    let csv = folder.join("detect.csv");
    let csv_arg = csv.to_str().unwrap();
    let (code, stdout, stderr) = vistr(&["detect", "--model", model_arg, "--data", data, "--out", csv_arg]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("false-alarm rate"), "{stdout}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for column in ["run", "frame", "cycle", "phase", "statistic", "threshold", "alarm", "degraded", "residual_deg_s"] {
        assert!(header.contains(&column), "{column} missing from {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()));
    assert!(!rows.iter().any(|r| r[0].starts_with("nominal-")), "fit runs are not streamed by default");
    // The 0.5 deg step injection is seen on almost every attacked frame.
    let step: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == "injection-step-r1").collect();
    let alarms = step.iter().filter(|r| r[7] == "1").count();
    assert!(alarms as f64 > 0.5 * step.len() as f64, "{alarms} alarms in {} frames", step.len());
    // `--out -`: the same rows on standard output, the summary on standard error,
    // and no part or temporary file left behind.
    let (code, piped, stderr) =
        vistr(&["detect", "--model", model_arg, "--data", data, "--run", "injection-step-r1", "--out", "-"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("false-alarm rate") && !piped.contains("false-alarm rate"), "{stderr}");
    let expected: Vec<&str> =
        text.lines().filter(|l| l.starts_with("run,") || l.starts_with("injection-step-r1,")).collect();
    assert_eq!(piped.lines().collect::<Vec<_>>(), expected);
    let leftovers: Vec<String> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(".vistr-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    // Refusals: a clear message, exit 1, nothing written.
    let none = folder.join("none.csv");
    let none_arg = none.to_str().unwrap();
    let (code, _, stderr) =
        vistr(&["detect", "--model", model_arg, "--data", data, "--run", "nope", "--out", none_arg]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--run nope: no such run"), "{stderr}");
    let missing = folder.join("missing.vmodel");
    let (code, _, stderr) = vistr(&["detect", "--model", missing.to_str().unwrap(), "--data", data, "--out", none_arg]);
    assert_eq!(code, 1);
    assert!(stderr.contains("missing.vmodel"), "{stderr}");
    // The file's I/O error is said once, not once per level of the chain.
    assert_eq!(stderr.matches("No such file").count(), 1, "{stderr}");
    let (code, _, stderr) = vistr(&["inspect", csv_arg]);
    assert_eq!(code, 1);
    assert!(stderr.contains("detect.csv"), "{stderr}");
    let tiny = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/tiny");
    let (code, _, stderr) = vistr(&["fit", "--data", tiny, "--out", folder.join("tiny.vmodel").to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(stderr.contains("nominal fit runs") && stderr.contains("at least 3 needed, got 2"), "{stderr}");
    assert!(!none.exists() && !folder.join("tiny.vmodel").exists());
}

#[test]
fn print_config_writes_a_preset_that_config_reads_back() {
    let folder = tempfile::tempdir().unwrap();
    let (code, text, stderr) = vistr(&["simulate", "--preset", "paper-sam", "--print-config"]);
    assert_eq!(code, 0, "{stderr}");
    let config: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(config["camera"]["intrinsics"]["width"], 640);
    assert!(config["noise"]["mask"]["boundary_event_rate"].as_f64().unwrap() > 0.0);
    assert_eq!(config["runs"].as_array().unwrap().len(), 59);
    let (code, noisy, _) = vistr(&["simulate", "--preset", "paper-noisy", "--print-config"]);
    assert_eq!(code, 0);
    let noisy: serde_json::Value = serde_json::from_str(&noisy).unwrap();
    assert_eq!(noisy["noise"]["mask"]["boundary_flip_prob"], 0.2);

    // Start from the small preset, keep two runs, simulate them.
    let (code, text, _) = vistr(&["simulate", "--preset", "small", "--print-config"]);
    assert_eq!(code, 0);
    let mut config: serde_json::Value = serde_json::from_str(&text).unwrap();
    let runs = config["runs"].as_array_mut().unwrap();
    runs.retain(|r| r["id"] == "nominal-00" || r["id"] == "fault-tracker-empty");
    let path = folder.path().join("two.json");
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    let out = folder.path().join("two");
    let (code, stdout, stderr) =
        vistr(&["simulate", "--config", path.to_str().unwrap(), "--seed", "2", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("wrote 2 runs") && stdout.contains("two.json"), "{stdout}");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(manifest["runs"][1]["fault"]["type"], "tracker_loss");
    assert_eq!(manifest["runs"][1]["fault"]["mode"], "empty");
    // The checked file prints back as the configuration it holds.
    let (code, again, _) = vistr(&["simulate", "--config", path.to_str().unwrap(), "--print-config"]);
    assert_eq!(code, 0);
    assert_eq!(serde_json::from_str::<serde_json::Value>(&again).unwrap(), config);
}

#[test]
fn a_bad_config_file_is_refused_naming_the_file_and_the_field() {
    let folder = tempfile::tempdir().unwrap();
    let (_, text, _) = vistr(&["simulate", "--preset", "small", "--print-config"]);
    let out = folder.path().join("never");
    let out_arg = out.to_str().unwrap();
    let cases = [
        ("syntax.json", text.replacen("\"fps\": 30.0,", "\"fps\": 30.0", 1), "syntax.json:3:3: not valid JSON"),
        ("type.json", text.replacen("\"cycles\": 1,", "\"cycles\": \"one\",", 1), "type.json:"),
        ("check.json", text.replacen("\"cycles\": 1,", "\"cycles\": 0,", 1), "check.json: field `runs[0].cycles`"),
    ];
    for (name, body, expected) in cases {
        let path = folder.path().join(name);
        std::fs::write(&path, body).unwrap();
        let (code, _, stderr) = vistr(&["simulate", "--config", path.to_str().unwrap(), "--out", out_arg]);
        assert_eq!(code, 1, "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: expected {expected:?} in {stderr}");
    }
    let (_, _, stderr) =
        vistr(&["simulate", "--config", folder.path().join("type.json").to_str().unwrap(), "--out", out_arg]);
    assert!(stderr.contains("field `runs[0].cycles`: invalid type: string \"one\""), "{stderr}");
    let missing = folder.path().join("missing.json");
    let (code, _, stderr) = vistr(&["simulate", "--config", missing.to_str().unwrap(), "--out", out_arg]);
    assert_eq!(code, 1);
    assert!(stderr.contains("missing.json"), "{stderr}");
    assert!(!out.exists());

    // Usage errors: a preset and a file at once, no output folder, an unknown preset.
    let (code, _, stderr) = vistr(&["simulate", "--preset", "small", "--config", "x.json", "--out", out_arg]);
    assert_eq!(code, 2, "{stderr}");
    let (code, _, _) = vistr(&["simulate", "--preset", "small"]);
    assert_eq!(code, 2);
    let (code, _, stderr) = vistr(&["simulate", "--preset", "paper-clean", "--out", out_arg]);
    assert_eq!(code, 2);
    for name in ["paper", "paper-noisy", "paper-sam", "small"] {
        assert!(stderr.contains(name), "{name} missing from {stderr}");
    }
}

#[test]
fn palette_masks_are_read_by_their_object_ids_from_simulation_to_detection() {
    let folder = tempfile::tempdir().unwrap();
    // The small preset with SAM-Track's labelled masks (robot 1, workpiece 2, gripper 3),
    // five fit runs and the run whose tracker loses the robot (but not the workpiece).
    let (code, text, _) = vistr(&["simulate", "--preset", "small", "--print-config"]);
    assert_eq!(code, 0);
    let mut config: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(config["masks"]["labels"], "binary", "--print-config shows the key and its default");
    config["masks"]["labels"] = "palette".into();
    let keep = ["nominal-00", "nominal-01", "nominal-02", "nominal-03", "nominal-04", "fault-tracker-empty"];
    config["runs"].as_array_mut().unwrap().retain(|r| keep.iter().any(|id| r["id"] == *id));
    let path = folder.path().join("palette.json");
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    let data = folder.path().join("palette");
    let data_arg = data.to_str().unwrap();
    let (code, _, stderr) = vistr(&["simulate", "--config", path.to_str().unwrap(), "--seed", "4", "--out", data_arg]);
    assert_eq!(code, 0, "{stderr}");
    let manifest_path = data.join("dataset.json");
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&manifest_path).unwrap()).unwrap();
    assert_eq!(manifest["object_ids"], serde_json::json!([1, 3]));

    let (code, stdout, stderr) = vistr(&["check", "--data", data_arg]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("object ids  1,3"), "{stdout}");

    let model = folder.path().join("palette.vmodel");
    let model_arg = model.to_str().unwrap();
    let (code, _, stderr) = vistr(&["fit", "--data", data_arg, "--out", model_arg]);
    assert_eq!(code, 0, "{stderr}");
    let (code, inspected, _) = vistr(&["inspect", model_arg]);
    assert_eq!(code, 0);
    assert!(inspected.contains("(robot labels 1,3)"), "{inspected}");

    let csv = folder.path().join("lost.csv");
    let (code, _, stderr) = vistr(&[
        "detect",
        "--model",
        model_arg,
        "--data",
        data_arg,
        "--run",
        "fault-tracker-empty",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let degraded = header.iter().position(|c| *c == "degraded_reason").expect("a degraded_reason column");
    let reasons: Vec<&str> = text.lines().skip(1).map(|l| l.split(',').nth(degraded).unwrap()).collect();
    let absent = reasons.iter().filter(|r| **r == "objects_absent").count();
    assert!(absent > 10, "the tracker loss's frames are objects_absent: {absent} of {}", reasons.len());
    assert!(!reasons.contains(&"empty_mask"), "not empty_mask: the image still shows the workpiece");

    // The same files read without the ids are other masks (the workpiece is the robot's):
    // detection refuses rather than misread them.
    let mut manifest = manifest;
    manifest.as_object_mut().unwrap().remove("object_ids");
    std::fs::write(&manifest_path, serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    let (code, _, stderr) =
        vistr(&["detect", "--model", model_arg, "--data", data_arg, "--out", csv.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("dataset.json: field `object_ids`: the masks' robot labels are none"), "{stderr}");
}
