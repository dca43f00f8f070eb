//! `vistr watch` on a `dir:` feed: a run folder written frame by frame as a tracker would
//! gives the rows `vistr detect` gives for the finished run; killed (SIGKILL) and restarted
//! it loses no frame and re-reports identically; stopped (SIGTERM) and restarted it reports
//! no frame twice; bad starts are refused.

mod common;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{RUN, fixture, frame_of, vistr};

/// Writes RUN into `live` as a tracker would: the header, then each frame's mask (written in
/// two halves) and its encoder row, the row first on every third frame, `pause` between
/// frames, then `END` unless `end` is false.
fn write_like_a_tracker(source: &Path, live: &Path, pause: Duration, end: bool) {
    std::fs::create_dir_all(live.join("masks")).unwrap();
    let encoder = std::fs::read_to_string(source.join("encoder.csv")).unwrap();
    let mut rows = encoder.lines();
    let mut csv = std::fs::File::create(live.join("encoder.csv")).unwrap();
    writeln!(csv, "{}", rows.next().unwrap()).unwrap();
    let mut masks: Vec<PathBuf> = std::fs::read_dir(source.join("masks")).unwrap().map(|e| e.unwrap().path()).collect();
    masks.sort();
    for (k, (mask, row)) in masks.iter().zip(rows).enumerate() {
        let bytes = std::fs::read(mask).unwrap();
        let target = live.join("masks").join(mask.file_name().unwrap());
        let write_mask = || {
            let mut file = std::fs::File::create(&target).unwrap();
            file.write_all(&bytes[..bytes.len() / 2]).unwrap();
            file.flush().unwrap();
            std::thread::sleep(Duration::from_millis(1));
            file.write_all(&bytes[bytes.len() / 2..]).unwrap();
        };
        if k % 3 == 0 {
            writeln!(csv, "{row}").unwrap();
            write_mask();
        } else {
            write_mask();
            writeln!(csv, "{row}").unwrap();
        }
        std::thread::sleep(pause);
    }
    if end {
        std::fs::write(live.join("END"), b"").unwrap();
    }
}

fn watch(live: &Path, out: &Path, checkpoint: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_vistr"))
        .args(["watch", "--model", fixture().model.to_str().unwrap(), "--cell", "press-1", "--grace", "0.2"])
        .arg("--feed")
        .arg(format!("dir:{}", live.display()))
        .arg("--out")
        .arg(out)
        .arg("--checkpoint")
        .arg(checkpoint)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("vistr watch starts")
}

/// The report's rows (header checked), the `cell` column removed.
fn rows(out: &Path) -> Vec<(u64, String)> {
    let text = std::fs::read_to_string(out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), format!("cell,{}", fixture().header));
    lines
        .map(|l| {
            let row = l.strip_prefix("press-1,").expect("every row is the cell's");
            (frame_of(row, 1), row.to_string())
        })
        .collect()
}

/// Waits until the report has at least `n` rows.
fn wait_for_rows(out: &Path, n: usize) {
    let started = Instant::now();
    while std::fs::read_to_string(out).map_or(0, |t| t.lines().count().saturating_sub(1)) < n {
        assert!(started.elapsed() < Duration::from_secs(120), "no {n} rows in {}", out.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn finish(child: Child) -> String {
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert!(output.status.success(), "{stderr}");
    stderr
}

#[test]
fn a_folder_written_frame_by_frame_gives_the_rows_of_vistr_detect() {
    let f = fixture();
    let folder = tempfile::tempdir().unwrap();
    let live = folder.path().join(RUN);
    let (out, checkpoint) = (folder.path().join("live.csv"), folder.path().join("state/press-1.ckpt"));
    let source = f.data.join("runs").join(RUN);
    std::fs::create_dir_all(&live).unwrap();
    let child = watch(&live, &out, &checkpoint);
    write_like_a_tracker(&source, &live, Duration::from_millis(2), true);
    let stderr = finish(child);
    assert!(stderr.contains("its feed ended"), "{stderr}");
    let live_rows = rows(&out);
    let offline: Vec<(u64, String)> = f.offline.iter().map(|(k, r)| (*k, r.clone())).collect();
    assert_eq!(live_rows.len(), offline.len());
    for (a, b) in live_rows.iter().zip(&offline) {
        assert_eq!(a, b, "frame {}", b.0);
    }
    assert!(checkpoint.exists());
}

/// A run being written by a tracker thread into a fresh folder, with where its report and
/// checkpoint go.
struct Tracked {
    _folder: tempfile::TempDir,
    live: PathBuf,
    out: PathBuf,
    checkpoint: PathBuf,
    writer: std::thread::JoinHandle<()>,
}

fn tracked_run() -> Tracked {
    let folder = tempfile::tempdir().unwrap();
    let live = folder.path().join(RUN);
    let (out, checkpoint) = (folder.path().join("live.csv"), folder.path().join("press-1.ckpt"));
    let source = fixture().data.join("runs").join(RUN);
    std::fs::create_dir_all(&live).unwrap();
    let writer = {
        let live = live.clone();
        std::thread::spawn(move || write_like_a_tracker(&source, &live, Duration::from_millis(4), true))
    };
    Tracked { _folder: folder, live, out, checkpoint, writer }
}

#[test]
fn killed_and_restarted_it_loses_no_frame_and_re_reports_identically() {
    let f = fixture();
    let Tracked { _folder, live, out, checkpoint, writer } = tracked_run();
    let mut child = watch(&live, &out, &checkpoint);
    wait_for_rows(&out, 100);
    child.kill().unwrap(); // SIGKILL: no chance to checkpoint
    child.wait().unwrap();
    let child = watch(&live, &out, &checkpoint);
    writer.join().unwrap();
    finish(child);
    let mut seen: BTreeMap<u64, String> = BTreeMap::new();
    let mut repeats = 0;
    for (frame, row) in rows(&out) {
        match seen.get(&frame) {
            Some(earlier) => {
                assert_eq!(earlier, &row, "frame {frame} re-reported differently");
                repeats += 1;
            }
            None => {
                seen.insert(frame, row);
            }
        }
    }
    assert_eq!(seen, f.offline, "every frame, as vistr detect reports it");
    // Frames after the last checkpoint (at most a second of them) were reported again.
    assert!(repeats <= 30, "{repeats} frames re-reported");
}

#[test]
fn stopped_by_sigterm_and_restarted_it_reports_each_frame_once() {
    let f = fixture();
    let Tracked { _folder, live, out, checkpoint, writer } = tracked_run();
    let child = watch(&live, &out, &checkpoint);
    wait_for_rows(&out, 80);
    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let stderr = finish(child);
    assert!(stderr.contains("stopped, checkpointed"), "{stderr}");
    let child = watch(&live, &out, &checkpoint);
    writer.join().unwrap();
    finish(child);
    let reported = rows(&out);
    let frames: Vec<u64> = reported.iter().map(|(k, _)| *k).collect();
    let expected: Vec<u64> = f.offline.keys().copied().collect();
    assert_eq!(frames, expected, "each frame once, in order");
    let offline: Vec<(u64, String)> = f.offline.iter().map(|(k, r)| (*k, r.clone())).collect();
    assert_eq!(reported, offline);
}

#[test]
fn bad_starts_are_refused_with_what_is_wrong() {
    let f = fixture();
    let folder = tempfile::tempdir().unwrap();
    let (out, ckpt) = (folder.path().join("o.csv"), folder.path().join("c.ckpt"));
    let (out, ckpt) = (out.to_str().unwrap(), ckpt.to_str().unwrap());
    let model = f.model.to_str().unwrap();
    let live = folder.path().join("live");
    std::fs::create_dir_all(&live).unwrap();
    let feed = format!("dir:{}", live.display());

    let missing = folder.path().join("absent.vmodel");
    let (code, _, stderr) =
        vistr(&["watch", "--model", missing.to_str().unwrap(), "--feed", &feed, "--out", out, "--checkpoint", ckpt]);
    assert_eq!(code, 1);
    assert!(stderr.contains("absent.vmodel"), "{stderr}");

    let nowhere = format!("dir:{}", folder.path().join("no-such-run").display());
    let (code, _, stderr) = vistr(&["watch", "--model", model, "--feed", &nowhere, "--out", out, "--checkpoint", ckpt]);
    assert_eq!(code, 1);
    assert!(stderr.contains("no-such-run"), "{stderr}");

    let (code, _, stderr) = vistr(&["watch", "--model", model, "--feed", "mqtt:x", "--out", out, "--checkpoint", ckpt]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--feed"), "{stderr}");

    let config = folder.path().join("watch.toml");
    std::fs::write(&config, "out = \"r.csv\"\n[[cell]]\nid = \"a\"\nmodel = \"m\"\nfeed = \"dir:x\"\n").unwrap();
    let (code, _, stderr) = vistr(&["watch", "--config", config.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(stderr.contains("watch.toml") && stderr.contains("checkpoint"), "{stderr}");

    // A report file of another detector is not appended to.
    std::fs::write(folder.path().join("o.csv"), "run,frame\nx,0\n").unwrap();
    let (code, _, stderr) = vistr(&["watch", "--model", model, "--feed", &feed, "--out", out, "--checkpoint", ckpt]);
    assert_eq!(code, 1);
    assert!(stderr.contains("another report"), "{stderr}");
}
