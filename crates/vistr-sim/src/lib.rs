#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod attack;
mod body;
mod camera;
mod config;
mod error;
mod fault;
mod ik;
mod job;
mod json_path;
mod labels;
mod mask_noise;
mod noise;
mod preview;
mod render;
mod robot;
mod seed;
mod shapes;
mod signature;
mod sim;
mod simulate;
mod tracker;

pub use attack::{AttackSpec, InjectionProfile};
pub use body::{ArmBody, GripperConfig};
pub use camera::{Camera, CameraConfig, Intrinsics};
pub use config::{
    HOUR_FRAMES, PAPER_PRESET_SEVERITIES_CM, PAPER_SEVERITIES_CM, Preset, RunKindSpec, RunSpec,
    SMALL_PRESET_SEVERITIES_CM, SimConfig, Split, hour_cycles,
};
pub use error::{Result, SimError};
pub use fault::{DroppedGap, FaultFrames, FaultSpec, LossMode, Occluder};
pub use ik::{IkSettings, solve_ik};
pub use job::{CyclePlan, JobConfig, JobTiming, KeyPoses, Motion, Phase, Segment, min_jerk};
pub use labels::{GRIPPER_LABEL, MaskLabels, MaskOutput, ROBOT_LABEL, ROBOT_OBJECT_IDS, WORKPIECE_LABEL, workpiece};
pub use mask_noise::{MAX_EVENT_FRAMES, MaskNoiseConfig, boundary};
pub use noise::NoiseConfig;
pub use preview::{PREVIEW_PHASES, PREVIEW_SEVERITY_CM, PreviewColumn, preview, write_preview};
pub use render::{render, render_brute_force, render_world_rays};
pub use robot::{JOINTS, JointSpec, Joints, LinkFrames, Robot};
pub use shapes::{Ray, Shape};
pub use signature::{AttackSignature, attack_signature};
pub use sim::{RunTrace, Simulator};
pub use simulate::{Progress, SimSummary, dataset_info, simulate};
