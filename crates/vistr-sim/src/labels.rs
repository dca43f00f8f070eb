//! SAM-Track's labelled masks: one label per object (the robot's links, a workpiece, the
//! gripper) instead of one binary mask of the robot.

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::shapes::Shape;

/// The label of the robot's links (base to flange).
pub const ROBOT_LABEL: u8 = 1;
/// The label of the workpiece waiting at the pick station.
pub const WORKPIECE_LABEL: u8 = 2;
/// The label of the gripper (body and fingers).
pub const GRIPPER_LABEL: u8 = 3;
/// The labels that are the robot, as the manifest's `object_ids` lists them.
pub const ROBOT_OBJECT_IDS: [u64; 2] = [ROBOT_LABEL as u64, GRIPPER_LABEL as u64];

/// What the masks hold (`masks.labels` in a configuration).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MaskLabels {
    /// Binary masks of the robot, as 1-bit PNGs (the default).
    #[default]
    Binary,
    /// SAM-Track's labelled masks, as 8-bit palette PNGs: the links [`ROBOT_LABEL`], a
    /// workpiece [`WORKPIECE_LABEL`], the gripper [`GRIPPER_LABEL`]; the manifest's
    /// `object_ids` is `[1, 3]`. The robot's labels are the binary mask exactly (tracker noise
    /// and faults included), so a reader honouring the ids sees what `binary` writes.
    Palette,
}

/// How masks are written (the `masks` key of a configuration).
#[derive(Clone, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaskOutput {
    /// Binary or labelled.
    pub labels: MaskLabels,
}

/// The workpiece: a 4 x 4 x 5 cm box standing on the table at the pick position (world frame,
/// which is the robot's base frame), static: the next part waiting to be picked, which the
/// gripper closes around at every pick and the arm passes over.
pub fn workpiece(pick_m: [f64; 3]) -> Shape {
    let half = Vector3::new(0.02, 0.02, 0.025);
    Shape::Cuboid { pose: Isometry3::translation(pick_m[0], pick_m[1], half.z), half }
}
