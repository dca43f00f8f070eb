//! The entry point: simulate every run of a configuration and write the dataset.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use vistr_data::{
    AngleUnit, Attack, AttackKind, DatasetInfo, DatasetWriter, Fault, FaultKind, Frame, FrameGap, MaskImage, ObjectIds,
    RunInfo, RunKind, RunWriter, TrackerLossMode,
};

use crate::attack::AttackSpec;
use crate::config::{RunKindSpec, SimConfig, Split};
use crate::error::Result;
use crate::fault::{FaultSpec, LossMode};
use crate::labels::{MaskLabels, ROBOT_OBJECT_IDS};
use crate::sim::{RunTrace, Simulator};

/// How far the simulation has got; passed to the progress callback after every chunk of frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Index of the run being written.
    pub run: usize,
    /// Number of runs.
    pub runs: usize,
    /// Its id.
    pub run_id: String,
    /// Frames written so far, over all runs.
    pub frames_done: usize,
    /// Frames to write, over all runs.
    pub frames_total: usize,
}

/// What [`simulate`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SimSummary {
    /// The dataset folder.
    pub root: PathBuf,
    /// Number of runs.
    pub runs: usize,
    /// Number of recorded frames over all runs (dropped frames are not counted).
    pub frames: usize,
}

/// Frames rendered and handed to the writer at a time (bounds memory).
const CHUNK: usize = 64;

/// The dataset facts of a configuration.
pub fn dataset_info(sim: &Simulator) -> DatasetInfo {
    let cfg = sim.config();
    DatasetInfo {
        robot: "yaskawa-gp8".into(),
        joints: sim.body().robot().joint_names().iter().map(|s| s.to_string()).collect(),
        angle_unit: AngleUnit::Deg,
        fps: cfg.fps,
        height: cfg.camera.intrinsics.height,
        width: cfg.camera.intrinsics.width,
        cycle_length: cfg.cycle_length(),
        object_ids: match cfg.masks.labels {
            MaskLabels::Binary => None,
            MaskLabels::Palette => Some(ObjectIds::new(ROBOT_OBJECT_IDS).expect("valid object ids")),
        },
    }
}

/// The manifest's entry for a run, in recorded frame numbers.
fn run_info(id: &str, cycles: usize, kind: &RunKindSpec, fault: Option<&FaultSpec>, trace: &RunTrace) -> RunInfo {
    let onset = trace.onset_frame.map(|k| trace.recorded_number(k));
    let fault = fault.zip(trace.fault.as_ref()).map(|(spec, frames)| Fault {
        kind: match spec {
            FaultSpec::Bump { .. } => FaultKind::Bump,
            FaultSpec::Occlusion { .. } => FaultKind::Occlusion,
            FaultSpec::TrackerLoss { mode, .. } => FaultKind::TrackerLoss {
                mode: match mode {
                    LossMode::Empty => TrackerLossMode::Empty,
                    LossMode::Garbage => TrackerLossMode::Garbage,
                },
            },
            FaultSpec::DroppedFrames { .. } => FaultKind::DroppedFrames {
                gaps: frames
                    .dropped
                    .iter()
                    .map(|&(first, missing)| FrameGap { after_frame: trace.recorded_number(first) - 1, missing })
                    .collect(),
            },
        },
        onset_frame: trace.recorded_number(frames.onset),
        end_frame: trace.recorded_number(frames.end),
        extra: spec.manifest_extra(),
    });
    RunInfo { id: id.to_string(), kind: run_kind(kind, onset), cycles, fault }
}

fn run_kind(kind: &RunKindSpec, onset_frame: Option<usize>) -> RunKind {
    match kind {
        RunKindSpec::Nominal { split } => RunKind::Nominal {
            split: match split {
                Split::Fit => vistr_data::Split::Fit,
                Split::Holdout => vistr_data::Split::Holdout,
            },
        },
        RunKindSpec::Attack(a) => RunKind::Attack(Attack {
            // Offsets are additive false data: an injection in the format's terms, told apart
            // by the extra key `form`.
            kind: match a {
                AttackSpec::Replay { .. } => AttackKind::Replay,
                AttackSpec::Injection { .. } | AttackSpec::Offset { .. } => AttackKind::Injection,
            },
            severity_cm: match a {
                AttackSpec::Replay { severity_cm, .. } => Some(*severity_cm),
                AttackSpec::Injection { .. } | AttackSpec::Offset { .. } => None,
            },
            onset_frame: onset_frame.expect("attack runs have an onset"),
            extra: a.manifest_extra(),
        }),
    }
}

/// Simulates every run of `config` with `seed` and writes the dataset to `out_dir` (which must
/// not exist or be empty; the dataset appears there only when complete). The output depends
/// only on the configuration and the seed, not on the number of threads.
///
/// # Errors
/// Invalid settings, unreachable key poses, the arm leaving the camera's view, or I/O errors
/// (see [`SimError`](crate::SimError)).
pub fn simulate(
    config: SimConfig,
    seed: u64,
    out_dir: &Path,
    mut progress: impl FnMut(&Progress),
) -> Result<SimSummary> {
    let sim = Simulator::new(config)?;
    let runs = sim.config().runs.len();
    let traces: Vec<_> = (0..runs).into_par_iter().map(|r| sim.trace(r, seed)).collect::<Result<_>>()?;
    let frames_total: usize = traces.iter().map(|t| t.recorded.len()).sum();
    let mut writer = DatasetWriter::create(out_dir, dataset_info(&sim))?;
    let mut frames_done = 0;
    for (r, trace) in traces.iter().enumerate() {
        let spec = &sim.config().runs[r];
        let mut run = writer.run(run_info(&spec.id, spec.cycles, &spec.kind, spec.fault.as_ref(), trace))?;
        for chunk in trace.recorded.chunks(CHUNK) {
            match sim.config().masks.labels {
                MaskLabels::Binary => write_chunk(&mut run, trace, chunk, |k| sim.frame_mask(trace, r, k, seed))?,
                MaskLabels::Palette => write_chunk(&mut run, trace, chunk, |k| sim.frame_labels(trace, r, k, seed))?,
            }
            frames_done += chunk.len();
            progress(&Progress { run: r, runs, run_id: spec.id.clone(), frames_done, frames_total });
        }
        run.finish()?;
    }
    let root = writer.finish()?;
    Ok(SimSummary { root, runs, frames: frames_total })
}

/// Renders the camera frames `chunk` of a trace in parallel and writes them.
fn write_chunk<M: MaskImage + Send>(
    run: &mut RunWriter<'_>,
    trace: &RunTrace,
    chunk: &[usize],
    mask: impl Fn(usize) -> Result<M> + Sync,
) -> Result<()> {
    let frames: Vec<Frame<M>> = chunk
        .par_iter()
        .map(|&k| {
            Ok(Frame {
                time_s: trace.times_s[k],
                reported: trace.reported.frame(k).to_vec(),
                truth: Some(trace.truth.frame(k).to_vec()),
                mask: mask(k)?,
            })
        })
        .collect::<Result<_>>()?;
    run.write_frames(&frames)?;
    Ok(())
}
