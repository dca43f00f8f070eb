//! The simulator's settings and the `paper` and `small` presets.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::attack::{AttackSpec, InjectionProfile};
use crate::body::GripperConfig;
use crate::camera::CameraConfig;
use crate::error::{Result, SimError};
use crate::job::{JobConfig, JobTiming};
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
pub struct RunSpec {
    /// Run id (the folder name under `runs/`).
    pub id: String,
    /// Number of cycles.
    pub cycles: usize,
    /// Nominal or attacked.
    pub kind: RunKindSpec,
}

/// Everything the simulator needs. Build one with [`SimConfig::preset`] and adjust fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
    /// The runs to record, in order.
    pub runs: Vec<RunSpec>,
}

/// Named configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's testbed: 480 x 640 masks, about 634 frames per cycle.
    Paper,
    /// The same structure at 120 x 160 and about 150 frames per cycle, for tests.
    Small,
}

impl FromStr for Preset {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Preset::Paper),
            "small" => Ok(Preset::Small),
            other => Err(SimError::InvalidConfig {
                field: "preset".into(),
                reason: format!("unknown preset `{other}` (expected `paper` or `small`)"),
            }),
        }
    }
}

/// Replay severities of the paper (cm).
pub const PAPER_SEVERITIES_CM: [f64; 4] = [0.2, 0.5, 1.0, 5.0];

/// The run list shared by both presets.
fn standard_runs() -> Vec<RunSpec> {
    let mut runs = Vec::new();
    for i in 0..10 {
        runs.push(RunSpec {
            id: format!("nominal-{i:02}"),
            cycles: 1,
            kind: RunKindSpec::Nominal { split: Split::Fit },
        });
    }
    for i in 0..5 {
        runs.push(RunSpec {
            id: format!("holdout-{i}"),
            cycles: 4,
            kind: RunKindSpec::Nominal { split: Split::Holdout },
        });
    }
    for sev in PAPER_SEVERITIES_CM {
        for r in 1..=3 {
            runs.push(RunSpec {
                id: format!("replay-{sev}cm-r{r}"),
                cycles: 4,
                kind: RunKindSpec::Attack(AttackSpec::Replay { severity_cm: sev, ramp: false, onset_cycle: 1 }),
            });
        }
    }
    for (profile, name, joints, magnitude_deg) in
        [(InjectionProfile::Step, "step", vec![1], 0.5), (InjectionProfile::Ramp, "ramp", vec![0], 1.0)]
    {
        for r in 1..=2 {
            runs.push(RunSpec {
                id: format!("injection-{name}-r{r}"),
                cycles: 4,
                kind: RunKindSpec::Attack(AttackSpec::Injection {
                    joints: joints.clone(),
                    magnitude_deg,
                    profile,
                    onset_cycle: 1,
                }),
            });
        }
    }
    for r in 1..=3 {
        runs.push(RunSpec {
            id: format!("stealthy-1cm-r{r}"),
            cycles: 4,
            kind: RunKindSpec::Attack(AttackSpec::Replay { severity_cm: 1.0, ramp: true, onset_cycle: 1 }),
        });
    }
    runs
}

impl SimConfig {
    /// A named configuration.
    pub fn preset(preset: Preset) -> Self {
        let (width, height, timing) = match preset {
            Preset::Paper => (640, 480, JobTiming::paper()),
            Preset::Small => (160, 120, JobTiming::paper().scaled(150.0 / 634.0)),
        };
        Self {
            fps: 30.0,
            camera: CameraConfig::overhead(width, height),
            gripper: GripperConfig::default(),
            job: JobConfig { timing, ..JobConfig::default() },
            noise: NoiseConfig::default(),
            runs: standard_runs(),
        }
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
        }
        Ok(())
    }
}
