//! What the watch tests share: a fitted cell and `vistr detect`'s report of one run.
// Each test file uses its own part of it.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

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

/// A running `vistr`, its standard error collected as it goes.
pub struct Running {
    child: Child,
    stderr: Arc<Mutex<String>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Running {
    /// Spawns `command` (standard output discarded).
    pub fn spawn(command: &mut Command) -> Self {
        let mut child = command.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("vistr starts");
        let stderr = Arc::new(Mutex::new(String::new()));
        let pipe = child.stderr.take().unwrap();
        let sink = Arc::clone(&stderr);
        let reader = std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(pipe).lines().map_while(Result::ok) {
                let mut text = sink.lock().unwrap();
                text.push_str(&line);
                text.push('\n');
            }
        });
        Self { child, stderr, reader: Some(reader) }
    }

    /// What it said on standard error so far.
    pub fn said(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }

    /// Waits until it has said `text`.
    pub fn wait_for(&self, text: &str) {
        let started = Instant::now();
        while !self.said().contains(text) {
            assert!(started.elapsed() < Duration::from_secs(60), "no `{text}` in: {}", self.said());
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILL: no chance to checkpoint.
    pub fn kill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
        self.reader.take().expect("read until now").join().unwrap();
    }

    /// Stops it gracefully (SIGTERM), checks it exits 0; its standard error.
    pub fn stop(mut self) -> String {
        term(&self.child);
        let status = self.child.wait().unwrap();
        self.reader.take().expect("read until now").join().unwrap();
        let said = self.stderr.lock().unwrap().clone();
        assert!(status.success(), "{said}");
        said
    }
}

impl Drop for Running {
    /// A test that fails leaves no process behind (a live feed never ends on its own).
    fn drop(&mut self) {
        if self.child.try_wait().is_ok_and(|status| status.is_none()) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Sends SIGTERM.
pub fn term(child: &Child) {
    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
}

/// RUN's messages in the live protocol, as a controller and a camera publish them: for each
/// frame, ("encoder", its reading), then ("mask", its mask message).
pub fn run_messages() -> Vec<(&'static str, Vec<u8>)> {
    use vistr_live::protocol::{encode_mask, encode_reading};
    let source = fixture().data.join("runs").join(RUN);
    let encoder = std::fs::read_to_string(source.join("encoder.csv")).unwrap();
    let mut messages = Vec::new();
    for row in encoder.lines().skip(1) {
        let fields: Vec<&str> = row.split(',').collect();
        let frame: u64 = fields[0].parse().unwrap();
        let time_s: f64 = fields[1].parse().unwrap();
        let angles: Vec<f64> = fields[2..].iter().map(|f| f.parse().unwrap()).collect();
        let png = std::fs::read(source.join("masks").join(format!("{frame:06}.png"))).unwrap();
        messages.push(("encoder", encode_reading(time_s, &angles)));
        messages.push(("mask", encode_mask(frame, time_s, &png)));
    }
    messages
}
