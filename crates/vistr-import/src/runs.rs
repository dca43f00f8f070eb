//! The run list: which recordings become which runs, and what each run is.
//!
//! Whether a run is nominal or attacked, fitted on or held out, and where an attack starts
//! are facts only the person who recorded it knows, so the importer never guesses them: they
//! come from command-line options (one run) or from a small TOML sidecar (many runs):
//!
//! ```toml
//! robot = "yaskawa-gp8"        # optional
//! cycle_length = 634           # optional: frames of one nominal cycle (default: frames / cycles)
//!
//! [[run]]
//! id = "nominal-00"
//! bag = "bags/nominal-00"      # `vistr import bag`: relative to this file
//! kind = "nominal"
//! split = "fit"                # nominal runs: fit (the default) or holdout
//! cycles = 1
//!
//! [[run]]
//! id = "replay-5cm"
//! bag = "bags/shift-2"
//! kind = "attack"
//! cycles = 4
//! start_s = 12.0               # optional cut: seconds from the recording's first mask
//! end_s = 95.5
//! attack = { type = "replay", onset_s = 21.1, severity_cm = 5.0 }   # or onset_frame = 634
//! ```
//!
//! `vistr import frames` takes `masks = "..."` and `encoder = "..."` instead of `bag`, and the
//! masks' times as `frame_times = "times.csv"` or `camera_start_s = 0.25` (with `--fps`).
//! Unknown keys are refused: a misspelt `split` must not silently make a holdout run a fit run.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::{Map, Value};
use vistr_data::{Attack, AttackKind, RunInfo, RunKind, Split};

use crate::error::{ImportError, Result};

/// Where an attack starts: a frame of the run, or seconds from its first frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Onset {
    /// 0-based frame of the imported run.
    Frame(usize),
    /// Seconds from the run's first frame: the first frame at or after it.
    Seconds(f64),
}

/// What a run is.
#[derive(Debug, Clone, PartialEq)]
pub enum Label {
    /// Attack-free.
    Nominal(Split),
    /// Attacked from `onset`.
    Attack {
        /// `replay`, `injection` or another type, kept verbatim.
        kind: String,
        /// Where it starts.
        onset: Onset,
        /// The physical deviation, when known.
        severity_cm: Option<f64>,
    },
}

/// Where a run's data comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// A rosbag2 bag (folder or single file).
    Bag(PathBuf),
    /// A tracker's mask folder and a controller log.
    Frames {
        /// The folder of `NNNNN.png` masks.
        masks: PathBuf,
        /// The controller's CSV.
        encoder: PathBuf,
        /// A CSV of the masks' times (`frame,time_s`), on the controller log's clock.
        frame_times: Option<PathBuf>,
        /// Without `frame_times`: the first mask's time on the controller log's clock (the
        /// others follow at the camera rate).
        camera_start_s: Option<f64>,
    },
}

/// One run to import.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// The run id (its folder name).
    pub id: String,
    /// Where its frames come from.
    pub source: Source,
    /// What it is.
    pub label: Label,
    /// How many back-to-back cycles it holds.
    pub cycles: usize,
    /// The part of the recording it is, seconds from the recording's first mask
    /// (`[start, end)`); `None`: the whole recording.
    pub range: Option<(f64, f64)>,
}

impl RunSpec {
    /// The manifest entry, once the run's frames are known: `onset_frame` is where the
    /// attack's onset falls among `times_s` (the run's frame times).
    ///
    /// # Errors
    /// An onset past the run's last frame.
    pub fn run_info(&self, times_s: &[f64]) -> std::result::Result<RunInfo, String> {
        let kind = match &self.label {
            Label::Nominal(split) => RunKind::Nominal { split: *split },
            Label::Attack { kind, onset, severity_cm } => {
                let onset_frame = match *onset {
                    Onset::Frame(frame) => frame,
                    Onset::Seconds(seconds) => times_s.partition_point(|&t| t < seconds),
                };
                if onset_frame >= times_s.len() {
                    return Err(format!(
                        "the attack's onset ({}) is past the run's last frame ({} frames, {:.3} s)",
                        match onset {
                            Onset::Frame(f) => format!("frame {f}"),
                            Onset::Seconds(s) => format!("{s} s"),
                        },
                        times_s.len(),
                        times_s.last().copied().unwrap_or(0.0)
                    ));
                }
                let kind = match kind.as_str() {
                    "replay" => AttackKind::Replay,
                    "injection" => AttackKind::Injection,
                    other => AttackKind::Other(other.to_string()),
                };
                RunKind::Attack(Attack {
                    kind,
                    severity_cm: *severity_cm,
                    onset_frame,
                    extra: Map::<String, Value>::new(),
                })
            }
        };
        Ok(RunInfo { id: self.id.clone(), kind, cycles: self.cycles, fault: None })
    }
}

/// The run list with the dataset facts a sidecar may give.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunList {
    /// The robot model, if given.
    pub robot: Option<String>,
    /// Frames of one nominal cycle, if given.
    pub cycle_length: Option<usize>,
    /// The runs, in the order given.
    pub runs: Vec<RunSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SidecarFile {
    robot: Option<String>,
    cycle_length: Option<usize>,
    #[serde(default)]
    run: Vec<SidecarRun>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SidecarRun {
    id: String,
    bag: Option<PathBuf>,
    masks: Option<PathBuf>,
    encoder: Option<PathBuf>,
    frame_times: Option<PathBuf>,
    camera_start_s: Option<f64>,
    kind: String,
    split: Option<String>,
    cycles: usize,
    start_s: Option<f64>,
    end_s: Option<f64>,
    attack: Option<SidecarAttack>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SidecarAttack {
    #[serde(rename = "type")]
    kind: String,
    onset_frame: Option<usize>,
    onset_s: Option<f64>,
    severity_cm: Option<f64>,
}

/// The label options of one run given on the command line, checked as a sidecar's are.
#[derive(Debug, Clone, Default)]
pub struct LabelOptions {
    /// `nominal` or `attack`.
    pub kind: Option<String>,
    /// `fit` or `holdout`.
    pub split: Option<String>,
    /// Cycles in the run.
    pub cycles: Option<usize>,
    /// The attack's type.
    pub attack_type: Option<String>,
    /// The attack's first frame.
    pub onset_frame: Option<usize>,
    /// The attack's start, seconds from the run's first frame.
    pub onset_s: Option<f64>,
    /// The physical deviation.
    pub severity_cm: Option<f64>,
    /// Where the run starts, seconds from the recording's first mask.
    pub start_s: Option<f64>,
    /// Where it ends (exclusive), seconds from the recording's first mask.
    pub end_s: Option<f64>,
}

impl LabelOptions {
    /// The run these options describe.
    ///
    /// # Errors
    /// A missing `--kind` or `--cycles`, or options that contradict each other.
    pub fn run_spec(&self, id: String, source: Source) -> Result<RunSpec> {
        let where_ = Path::new("command line");
        let kind = self.kind.as_deref().ok_or_else(|| {
            ImportError::runs(where_, "say what the run is: --kind nominal (with --split fit|holdout) or --kind attack (with --attack-type and --onset-frame or --onset-s), or give a run list with --runs FILE.toml")
        })?;
        let cycles =
            self.cycles.ok_or_else(|| ImportError::runs(where_, "--cycles N: how many cycles the run holds"))?;
        let attack = (self.attack_type.is_some() || self.onset_frame.is_some() || self.onset_s.is_some()).then(|| {
            SidecarAttack {
                kind: self.attack_type.clone().unwrap_or_default(),
                onset_frame: self.onset_frame,
                onset_s: self.onset_s,
                severity_cm: self.severity_cm,
            }
        });
        let label = label_of(kind, self.split.as_deref(), attack).map_err(|m| ImportError::runs(where_, m))?;
        check_range(self.start_s, self.end_s).map_err(|m| ImportError::runs(where_, m))?;
        Ok(RunSpec {
            id,
            source,
            label,
            cycles: check_cycles(cycles).map_err(|m| ImportError::runs(where_, m))?,
            range: range_of(self.start_s, self.end_s),
        })
    }
}

/// Reads a sidecar run list; relative paths are taken from the sidecar's folder.
///
/// # Errors
/// A file that cannot be read, TOML that does not parse, an unknown key, or a run whose
/// keys contradict each other, each naming the file and the run.
pub fn read_run_list(path: &Path) -> Result<RunList> {
    let text = std::fs::read_to_string(path).map_err(|e| ImportError::input(path, None, e.to_string()))?;
    let file: SidecarFile = toml::from_str(&text).map_err(|e| {
        let line = e.span().map(|span| text[..span.start].lines().count().max(1) as u64);
        ImportError::input(path, line, e.message().to_string())
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut runs = Vec::with_capacity(file.run.len());
    for (index, run) in file.run.into_iter().enumerate() {
        let refuse = |message: String| ImportError::runs(path, format!("run[{index}] (id `{}`): {message}", run.id));
        let source = match (&run.bag, &run.masks, &run.encoder) {
            (Some(bag), None, None) => Source::Bag(base.join(bag)),
            (None, Some(masks), Some(encoder)) => Source::Frames {
                masks: base.join(masks),
                encoder: base.join(encoder),
                frame_times: run.frame_times.as_ref().map(|f| base.join(f)),
                camera_start_s: run.camera_start_s,
            },
            _ => return Err(refuse("give either `bag`, or `masks` and `encoder`".into())),
        };
        if matches!(source, Source::Bag(_)) && (run.frame_times.is_some() || run.camera_start_s.is_some()) {
            return Err(refuse(
                "frame_times and camera_start_s are for mask folders; a bag's masks carry their stamps".into(),
            ));
        };
        let label = label_of(&run.kind, run.split.as_deref(), run.attack).map_err(&refuse)?;
        check_range(run.start_s, run.end_s).map_err(&refuse)?;
        let cycles = check_cycles(run.cycles).map_err(&refuse)?;
        let range = range_of(run.start_s, run.end_s);
        runs.push(RunSpec { id: run.id.clone(), source, label, cycles, range });
    }
    if runs.is_empty() {
        return Err(ImportError::runs(path, "no [[run]] entries"));
    }
    for (k, run) in runs.iter().enumerate() {
        if runs[..k].iter().any(|other| other.id == run.id) {
            return Err(ImportError::runs(path, format!("run id `{}` is given twice", run.id)));
        }
    }
    Ok(RunList { robot: file.robot, cycle_length: file.cycle_length, runs })
}

fn label_of(kind: &str, split: Option<&str>, attack: Option<SidecarAttack>) -> std::result::Result<Label, String> {
    match (kind, attack) {
        ("nominal", None) => {
            let split = match split.unwrap_or("fit") {
                "fit" => Split::Fit,
                "holdout" => Split::Holdout,
                other => return Err(format!("split `{other}`: fit or holdout")),
            };
            Ok(Label::Nominal(split))
        }
        ("nominal", Some(_)) => Err("a nominal run has no attack".into()),
        ("attack", None) => Err("an attack run needs its attack: type and onset_frame or onset_s".into()),
        ("attack", Some(attack)) => {
            if split.is_some() {
                return Err("split is for nominal runs; an attack run is never fitted on".into());
            }
            if attack.kind.is_empty() {
                return Err("the attack needs its type (replay, injection, ...)".into());
            }
            let onset = match (attack.onset_frame, attack.onset_s) {
                (Some(frame), None) => Onset::Frame(frame),
                (None, Some(seconds)) if seconds.is_finite() && seconds >= 0.0 => Onset::Seconds(seconds),
                (None, Some(seconds)) => return Err(format!("onset_s {seconds} must be a time >= 0")),
                _ => return Err("the attack needs exactly one of onset_frame and onset_s".into()),
            };
            if let Some(severity) = attack.severity_cm
                && !(severity.is_finite() && severity >= 0.0)
            {
                return Err(format!("severity_cm {severity} must be >= 0"));
            }
            Ok(Label::Attack { kind: attack.kind, onset, severity_cm: attack.severity_cm })
        }
        (other, _) => Err(format!("kind `{other}`: nominal or attack")),
    }
}

/// A cut from its optional ends; an open end reaches the recording's end.
fn range_of(start: Option<f64>, end: Option<f64>) -> Option<(f64, f64)> {
    match (start, end) {
        (None, None) => None,
        (start, end) => Some((start.unwrap_or(f64::NEG_INFINITY), end.unwrap_or(f64::INFINITY))),
    }
}

fn check_range(start: Option<f64>, end: Option<f64>) -> std::result::Result<(), String> {
    if start.is_some_and(|s| !s.is_finite()) || end.is_some_and(|e| !e.is_finite()) {
        return Err("start_s and end_s must be finite".into());
    }
    if let (Some(s), Some(e)) = (start, end)
        && s >= e
    {
        return Err(format!("start_s {s} must be before end_s {e}"));
    }
    Ok(())
}

fn check_cycles(cycles: usize) -> std::result::Result<usize, String> {
    if cycles == 0 { Err("cycles must be at least 1".into()) } else { Ok(cycles) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sidecar(text: &str) -> Result<RunList> {
        let folder = tempfile::tempdir().unwrap();
        let path = folder.path().join("runs.toml");
        std::fs::write(&path, text).unwrap();
        read_run_list(&path)
    }

    #[test]
    fn a_sidecar_gives_each_runs_source_label_and_cut() {
        let list = sidecar(
            "robot = \"gp8\"\n[[run]]\nid = \"a\"\nbag = \"x.mcap\"\nkind = \"nominal\"\nsplit = \"holdout\"\ncycles = 2\n\
             [[run]]\nid = \"b\"\nmasks = \"m\"\nencoder = \"e.csv\"\nkind = \"attack\"\ncycles = 1\nstart_s = 1.5\nend_s = 9.0\n\
             attack = { type = \"replay\", onset_s = 2.0, severity_cm = 0.5 }\n",
        )
        .unwrap();
        assert_eq!(list.robot.as_deref(), Some("gp8"));
        assert_eq!(list.runs[0].label, Label::Nominal(Split::Holdout));
        assert!(matches!(&list.runs[0].source, Source::Bag(p) if p.ends_with("x.mcap")));
        assert_eq!(list.runs[1].range, Some((1.5, 9.0)));
        let info = list.runs[1].run_info(&[0.0, 1.0, 2.0, 3.0]).unwrap();
        assert_eq!(info.attack().unwrap().onset_frame, 2);
        assert!(list.runs[1].run_info(&[0.0, 1.0]).unwrap_err().contains("past the run's last frame"));
    }

    #[test]
    fn a_sidecar_that_is_unclear_is_refused_naming_the_run() {
        let base = "[[run]]\nid = \"a\"\nbag = \"x\"\ncycles = 1\n";
        for (extra, expected) in [
            ("kind = \"nominal\"\nsplitt = \"holdout\"\n", "unknown field `splitt`"),
            ("kind = \"attack\"\n", "run[0] (id `a`): an attack run needs its attack"),
            ("kind = \"attack\"\nattack = { type = \"replay\" }\n", "exactly one of onset_frame and onset_s"),
            ("kind = \"nominal\"\nsplit = \"train\"\n", "split `train`"),
            ("kind = \"nominal\"\nstart_s = 5.0\nend_s = 1.0\n", "start_s 5 must be before end_s 1"),
            ("kind = \"normal\"\n", "kind `normal`"),
        ] {
            let error = sidecar(&format!("{base}{extra}")).unwrap_err().to_string();
            assert!(error.contains("runs.toml") && error.contains(expected), "{extra}: {error}");
        }
        let twice = sidecar(&format!("{base}kind = \"nominal\"\n{base}kind = \"nominal\"\n")).unwrap_err();
        assert!(twice.to_string().contains("`a` is given twice"));
    }

    #[test]
    fn command_line_labels_are_never_guessed() {
        let source = Source::Bag("b".into());
        let error = LabelOptions::default().run_spec("r".into(), source.clone()).unwrap_err();
        assert!(error.to_string().contains("--kind nominal"), "{error}");
        let options = LabelOptions { kind: Some("nominal".into()), cycles: Some(3), ..Default::default() };
        assert_eq!(options.run_spec("r".into(), source).unwrap().label, Label::Nominal(Split::Fit));
    }
}
