//! The simulator's settings, the presets and their run lists, and reading a configuration
//! from JSON.

use std::path::Path;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::attack::{AttackSpec, InjectionProfile};
use crate::body::GripperConfig;
use crate::camera::CameraConfig;
use crate::error::{Result, SimError};
use crate::fault::{DroppedGap, FaultSpec, LossMode, Occluder};
use crate::job::{JobConfig, JobTiming};
use crate::labels::MaskOutput;
use crate::mask_noise::MaskNoiseConfig;
use crate::noise::NoiseConfig;

/// Whether a nominal run may be used for fitting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Usable for fitting.
    Fit,
    /// Kept out of fitting (false-alarm measurement).
    Holdout,
}

/// What a run records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunKindSpec {
    /// Attack-free cycles.
    Nominal {
        /// Fit or holdout.
        split: Split,
    },
    /// Clean cycles, then an attack.
    Attack(AttackSpec),
}

/// One run: back-to-back cycles of the job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Run id (the folder name under `runs/`).
    pub id: String,
    /// Number of cycles.
    pub cycles: usize,
    /// Nominal or attacked.
    pub kind: RunKindSpec,
    /// A camera-side fault during the run (none: a clean recording).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<FaultSpec>,
}

impl RunSpec {
    /// A clean nominal run.
    pub fn nominal(id: impl Into<String>, cycles: usize, split: Split) -> Self {
        Self { id: id.into(), cycles, kind: RunKindSpec::Nominal { split }, fault: None }
    }

    /// An attacked run without a fault.
    pub fn attack(id: impl Into<String>, cycles: usize, attack: AttackSpec) -> Self {
        Self { id: id.into(), cycles, kind: RunKindSpec::Attack(attack), fault: None }
    }

    /// The same run with `fault`.
    pub fn with_fault(self, fault: FaultSpec) -> Self {
        Self { fault: Some(fault), ..self }
    }
}

/// Everything the simulator needs. Build one with [`SimConfig::preset`] and adjust fields, or
/// read one from JSON with [`SimConfig::from_json`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Camera and encoder sampling rate (frames per second).
    pub fps: f64,
    /// The overhead camera.
    pub camera: CameraConfig,
    /// The gripper on the flange.
    pub gripper: GripperConfig,
    /// The taught job.
    pub job: JobConfig,
    /// Nominal variability.
    pub noise: NoiseConfig,
    /// How masks are written: binary (the default, also when the key is absent) or
    /// SAM-Track's labelled palette masks.
    #[serde(default)]
    pub masks: MaskOutput,
    /// The runs to record, in order.
    pub runs: Vec<RunSpec>,
}

/// Named configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's testbed: 480 x 640 masks, about 634 frames per cycle, vistr's default
    /// tracker noise.
    Paper,
    /// The paper preset with twice the tracker noise: every probability of
    /// [`MaskNoiseConfig`] doubled, radii unchanged.
    PaperNoisy,
    /// The paper preset with tracker noise at the paper's own level (SAM-Track on the real
    /// cell): [`MaskNoiseConfig::sam_track`].
    PaperSam,
    /// A short run list at 120 x 160 and about 150 frames per cycle, for tests.
    Small,
}

impl Preset {
    /// Every preset, in the order the help lists them.
    pub const ALL: [Preset; 4] = [Preset::Paper, Preset::PaperNoisy, Preset::PaperSam, Preset::Small];

    /// The preset's name, as `--preset` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::PaperNoisy => "paper-noisy",
            Preset::PaperSam => "paper-sam",
            Preset::Small => "small",
        }
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Preset {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self> {
        Preset::ALL.into_iter().find(|p| p.name() == s).ok_or_else(|| {
            let names: Vec<String> = Preset::ALL.iter().map(|p| format!("`{p}`")).collect();
            SimError::InvalidConfig {
                field: "preset".into(),
                reason: format!("unknown preset `{s}` (expected one of {})", names.join(", ")),
            }
        })
    }
}

/// Replay severities of the paper (cm).
pub const PAPER_SEVERITIES_CM: [f64; 4] = [0.2, 0.5, 1.0, 5.0];

/// Replay severities of the paper presets' run list (cm): the paper's and two below them.
pub const PAPER_PRESET_SEVERITIES_CM: [f64; 6] = [0.05, 0.1, 0.2, 0.5, 1.0, 5.0];

/// Replay severities of the small preset's run list (cm).
pub const SMALL_PRESET_SEVERITIES_CM: [f64; 5] = [0.1, 0.2, 0.5, 1.0, 5.0];

/// Frames the hour-long holdout stream must reach: 3,600 s at 30 fps.
pub const HOUR_FRAMES: usize = 108_000;

/// The number of cycles of the hour-long stream: the fewest whose nominal length reaches
/// [`HOUR_FRAMES`] frames at 30 fps.
pub fn hour_cycles(timing: &JobTiming) -> usize {
    let cycle_frames = timing.cycle_s() * 30.0;
    (HOUR_FRAMES as f64 / cycle_frames - 1e-9).ceil() as usize
}

/// The run lists of the presets. The paper presets' list starts with the runs of the list
/// before issue 16 (fit runs, then the first five holdout runs) at the same indices, because
/// the random streams are keyed by run index: those runs are byte-identical to what earlier
/// measurements used. Everything added comes after them.
fn standard_runs(small: bool, timing: &JobTiming, fps: f64, width: usize) -> Vec<RunSpec> {
    let cycle_s = timing.cycle_s();
    // Fault durations are the paper cell's seconds; the small preset's program runs 634/150
    // times faster, and its faults are shorter by the same factor.
    let time = cycle_s / JobTiming::paper().cycle_s();
    let px = width as f64 / 640.0;
    // A moment `cycles` nominal cycles into a run, on a frame.
    let at = |cycles: f64| (cycles * cycle_s * fps).round() / fps;
    let frames_s = |frames: f64| frames / fps;

    let mut runs = Vec::new();
    for i in 0..10 {
        runs.push(RunSpec::nominal(format!("nominal-{i:02}"), 1, Split::Fit));
    }
    for i in 0..if small { 5 } else { 12 } {
        runs.push(RunSpec::nominal(format!("holdout-{i}"), 4, Split::Holdout));
    }
    if !small {
        runs.push(RunSpec::nominal("hour-0", hour_cycles(timing), Split::Holdout));
    }
    let severities: &[f64] = if small { &SMALL_PRESET_SEVERITIES_CM } else { &PAPER_PRESET_SEVERITIES_CM };
    for &sev in severities {
        for r in 1..=3 {
            runs.push(RunSpec::attack(
                format!("replay-{sev}cm-r{r}"),
                4,
                AttackSpec::Replay { severity_cm: sev, ramp: false, onset_cycle: 1 },
            ));
        }
    }
    for (profile, name, joints, magnitude_deg) in
        [(InjectionProfile::Step, "step", vec![1], 0.5), (InjectionProfile::Ramp, "ramp", vec![0], 1.0)]
    {
        for r in 1..=2 {
            runs.push(RunSpec::attack(
                format!("injection-{name}-r{r}"),
                4,
                AttackSpec::Injection { joints: joints.clone(), magnitude_deg, profile, onset_cycle: 1 },
            ));
        }
    }
    for r in 1..=3 {
        runs.push(RunSpec::attack(
            format!("stealthy-1cm-r{r}"),
            4,
            AttackSpec::Replay { severity_cm: 1.0, ramp: true, onset_cycle: 1 },
        ));
    }

    // Camera-side faults on nominal holdout runs of 4 cycles, starting in cycle 1 or 2.
    let fault_run = |id: &str, fault: FaultSpec| RunSpec::nominal(id, 4, Split::Holdout).with_fault(fault);
    let bump = |onset: f64, shift: f64, rotation_deg: f64| FaultSpec::Bump {
        onset_s: at(onset),
        shift_px: [shift, shift],
        rotation_deg,
    };
    // A person's arm reaching in from the bottom edge (where the robot's base is) over the
    // turret and withdrawing; the tracker merges a band of the sleeve with the robot.
    let arm = FaultSpec::Occlusion {
        onset_s: at(1.3),
        duration_s: 3.0 * time,
        occluder: Occluder::Arm {
            shoulder_px: [230.0 * px, 560.0 * px],
            reach_px: [330.0 * px, 300.0 * px],
            width_px: 70.0 * px,
        },
        leak_px: 6.0 * px,
    };
    // A box carried across the view at about 0.5 m/s (220 px/s), over the arm's path.
    let boxed = FaultSpec::Occlusion {
        onset_s: at(2.1),
        duration_s: 3.5 * time,
        occluder: Occluder::Box {
            size_px: [130.0 * px, 100.0 * px],
            angle_deg: 10.0,
            from_px: [-64.0 * px, 250.0 * px],
            to_px: [704.0 * px, 200.0 * px],
        },
        leak_px: 0.0,
    };
    let loss = |onset: f64, mode| FaultSpec::TrackerLoss { onset_s: at(onset), duration_s: 1.5 * time, mode };
    // Several gaps of 1-10 frames and one of about 2 s (60 frames; 14 in the small preset).
    let long_gap = (60.0 * time).round() as usize;
    let dropped = |start: f64, sizes: [usize; 5]| FaultSpec::DroppedFrames {
        gaps: sizes
            .iter()
            .enumerate()
            .map(|(k, &frames)| DroppedGap { at_s: at(start + 0.17 * k as f64), frames })
            .collect(),
    };
    if small {
        runs.push(fault_run("fault-bump-1px", bump(1.42, 1.0, 0.0)));
        runs.push(fault_run("fault-occlusion-r1", arm));
        runs.push(fault_run("fault-tracker-empty", loss(1.5, LossMode::Empty)));
        runs.push(fault_run("fault-tracker-garbage", loss(2.4, LossMode::Garbage)));
        runs.push(fault_run("fault-dropped-r1", dropped(1.2, [1, 3, 10, long_gap, 5])));
    } else {
        runs.push(fault_run("fault-bump-2px", bump(1.42, 2.0, 0.0)));
        runs.push(fault_run("fault-bump-4px", bump(2.25, 4.0, 0.0)));
        runs.push(fault_run("fault-rotate-0.5deg", bump(1.6, 0.0, 0.5)));
        runs.push(fault_run("fault-occlusion-r1", arm));
        runs.push(fault_run("fault-occlusion-r2", boxed));
        runs.push(fault_run("fault-tracker-empty", loss(1.5, LossMode::Empty)));
        runs.push(fault_run("fault-tracker-garbage", loss(2.4, LossMode::Garbage)));
        runs.push(fault_run("fault-dropped-r1", dropped(1.2, [1, 3, 10, long_gap, 5])));
        runs.push(fault_run("fault-dropped-r2", dropped(2.1, [2, 7, long_gap, 1, 4])));
    }

    // Blinding during an attack: a replay from cycle 1 while the tracker loses the arm (empty
    // masks) for about 20 s, from 2 s after the onset.
    let blind_severities: &[f64] = if small { &[5.0] } else { &[5.0, 1.0] };
    for &sev in blind_severities {
        runs.push(
            RunSpec::attack(
                format!("blind-replay-{sev}cm"),
                4,
                AttackSpec::Replay { severity_cm: sev, ramp: false, onset_cycle: 1 },
            )
            .with_fault(FaultSpec::TrackerLoss {
                onset_s: at(1.0) + frames_s((60.0 * time).round()),
                duration_s: frames_s((600.0 * time).round()),
                mode: LossMode::Empty,
            }),
        );
    }
    runs
}

impl SimConfig {
    /// A named configuration.
    pub fn preset(preset: Preset) -> Self {
        let small = preset == Preset::Small;
        let (width, height, timing) =
            if small { (160, 120, JobTiming::paper().scaled(150.0 / 634.0)) } else { (640, 480, JobTiming::paper()) };
        let mask = match preset {
            Preset::Paper | Preset::Small => MaskNoiseConfig::default(),
            Preset::PaperNoisy => MaskNoiseConfig::default().with_probabilities_scaled(2.0),
            Preset::PaperSam => MaskNoiseConfig::sam_track(),
        };
        let fps = 30.0;
        Self {
            fps,
            camera: CameraConfig::overhead(width, height),
            gripper: GripperConfig::default(),
            runs: standard_runs(small, &timing, fps, width),
            job: JobConfig { timing, ..JobConfig::default() },
            noise: NoiseConfig { mask, ..NoiseConfig::default() },
            masks: MaskOutput::default(),
        }
    }

    /// Reads a whole configuration from JSON (the format [`SimConfig::to_json`] writes) and
    /// checks it; `path` names the file in error messages.
    ///
    /// # Errors
    /// [`SimError::ConfigFile`]: JSON that does not parse (with the line and column), a field
    /// that is missing, unknown or of the wrong type (with its JSON path, line and column),
    /// or a value [`SimConfig::check`] refuses (with its path).
    pub fn from_json(path: &Path, text: &str) -> Result<Self> {
        let config: SimConfig = serde_json::from_str(text).map_err(|e| {
            let (line, column) = (e.line(), e.column());
            let message = e.to_string();
            // serde_json appends the position, which the error carries on its own.
            let message = message.rsplit_once(" at line ").map_or(message.as_str(), |(m, _)| m).to_string();
            let (mut line, mut column) = (line, column);
            let field = match e.classify() {
                serde_json::error::Category::Data => {
                    // An unknown key is best shown where it is.
                    let unknown = message.strip_prefix("unknown field `").and_then(|m| m.split_once('`'));
                    if let Some((l, c)) =
                        unknown.and_then(|(key, _)| crate::json_path::key_before(text, key, line, column))
                    {
                        (line, column) = (l, c);
                    }
                    Some(crate::json_path::path_at(text, line, column))
                }
                _ => None,
            };
            SimError::ConfigFile { path: path.to_path_buf(), line, column, field, message }
        })?;
        config.check().map_err(|e| match e {
            SimError::InvalidConfig { field, reason } => SimError::ConfigFile {
                path: path.to_path_buf(),
                line: 0,
                column: 0,
                field: Some(field),
                message: reason,
            },
            other => other,
        })?;
        Ok(config)
    }

    /// Reads and checks the configuration file at `path` (see [`SimConfig::from_json`]).
    ///
    /// # Errors
    /// [`SimError::ConfigFile`] for an unreadable file or a bad configuration.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::ConfigFile {
            path: path.to_path_buf(),
            line: 0,
            column: 0,
            field: None,
            message: e.to_string(),
        })?;
        Self::from_json(path, &text)
    }

    /// The configuration as pretty-printed JSON, ending in a newline.
    pub fn to_json(&self) -> String {
        let mut text = serde_json::to_string_pretty(self).expect("a configuration always serializes");
        text.push('\n');
        text
    }

    /// Nominal cycle length in frames (rounded).
    pub fn cycle_length(&self) -> usize {
        (self.job.timing.cycle_s() * self.fps).round() as usize
    }

    /// Checks every setting that can be checked without solving the kinematics.
    ///
    /// # Errors
    /// [`SimError::InvalidConfig`] naming the first bad field.
    pub fn check(&self) -> Result<()> {
        if !(self.fps > 0.0 && self.fps.is_finite()) {
            return Err(SimError::InvalidConfig {
                field: "fps".into(),
                reason: format!("must be positive, got {}", self.fps),
            });
        }
        self.camera.build()?;
        self.job.check()?;
        self.noise.check()?;
        if self.runs.is_empty() {
            return Err(SimError::InvalidConfig { field: "runs".into(), reason: "no runs to record".into() });
        }
        let mut ids = std::collections::HashSet::new();
        for (i, run) in self.runs.iter().enumerate() {
            let field = format!("runs[{i}]");
            if run.id.is_empty()
                || run.id.contains(['/', '\\'])
                || run.id.starts_with('.')
                || !ids.insert(run.id.as_str())
            {
                return Err(SimError::InvalidConfig {
                    field: format!("{field}.id"),
                    reason: format!("`{}` is empty, a path, or repeated", run.id),
                });
            }
            if run.cycles == 0 {
                return Err(SimError::InvalidConfig {
                    field: format!("{field}.cycles"),
                    reason: "must be at least 1".into(),
                });
            }
            if let RunKindSpec::Attack(a) = &run.kind {
                a.check(&format!("{field}.attack"), run.cycles)?;
            }
            if let Some(fault) = &run.fault {
                if run.kind == (RunKindSpec::Nominal { split: Split::Fit }) {
                    return Err(SimError::InvalidConfig {
                        field: format!("{field}.fault"),
                        reason: "a fit run must be a clean recording: make it a holdout run".into(),
                    });
                }
                fault.check(&format!("{field}.fault"))?;
            }
        }
        Ok(())
    }
}
