//! The arm's solid body: base, links and gripper as capsules and boxes attached to the link
//! frames, with radii from the GP8's outline drawing (approximate, see `docs/simulator.md`).

use nalgebra::{Isometry3, Point3, Vector3};

use crate::robot::{Joints, LinkFrames, Robot};
use crate::shapes::Shape;

/// Gripper dimensions (a two-finger parallel gripper on the flange).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    /// Length of the gripper body along the tool axis (m).
    pub body_length: f64,
    /// Width of the gripper body across the fingers' travel (m).
    pub body_width: f64,
    /// Depth of the gripper body (m).
    pub body_depth: f64,
    /// Finger length beyond the body (m).
    pub finger_length: f64,
    /// Finger thickness along the travel (m).
    pub finger_thickness: f64,
    /// Finger width (m).
    pub finger_width: f64,
    /// Gap between the fingers when open (m).
    pub open_gap: f64,
    /// Gap when closed on the part (m).
    pub closed_gap: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            body_length: 0.07,
            body_width: 0.10,
            body_depth: 0.05,
            finger_length: 0.07,
            finger_thickness: 0.014,
            finger_width: 0.024,
            open_gap: 0.07,
            closed_gap: 0.04,
        }
    }
}

impl GripperConfig {
    /// Tool centre point offset along tool0's z: between the fingers, 1 cm above their tips.
    pub fn tcp_offset(&self) -> f64 {
        self.body_length + self.finger_length - 0.01
    }
}

/// The robot with its body geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmBody {
    robot: Robot,
    gripper: GripperConfig,
    /// Solids fixed to each link frame (index as in [`LinkFrames::links`]).
    link_shapes: Vec<(usize, Shape)>,
}

fn cap(a: [f64; 3], b: [f64; 3], radius: f64) -> Shape {
    Shape::Capsule { a: Point3::from(a), b: Point3::from(b), radius }
}

impl ArmBody {
    /// The GP8 with the given gripper.
    pub fn gp8(gripper: GripperConfig) -> Self {
        let robot = Robot::gp8(gripper.tcp_offset());
        let link_shapes = vec![
            // Base: the fixed casting on the floor plate.
            (
                0,
                Shape::Cuboid {
                    pose: Isometry3::translation(0.0, 0.0, 0.075),
                    half: Vector3::new(0.115, 0.115, 0.075),
                },
            ),
            // S turret, rotating with link 1 (whose origin is 0.33 m up, at the L axis height).
            (1, cap([0.0, 0.0, -0.17], [0.0, 0.0, -0.06], 0.095)),
            // L-axis housing with its motor, across the shoulder.
            (1, cap([0.04, -0.10, 0.0], [0.04, 0.10, 0.0], 0.075)),
            // Upper arm (L to U axis).
            (2, cap([0.0, 0.0, 0.0], [0.0, 0.0, 0.345], 0.055)),
            // U-axis housing.
            (3, cap([0.0, -0.085, 0.0], [0.0, 0.085, 0.0], 0.065)),
            // Forearm with the R motor behind the elbow, along the R axis.
            (3, cap([-0.11, 0.0, 0.04], [0.29, 0.0, 0.04], 0.05)),
            // Wrist (B-axis) housing, rolling with R.
            (4, cap([0.0, -0.045, 0.0], [0.0, 0.045, 0.0], 0.042)),
            // T axis and flange.
            (6, cap([0.0, 0.0, 0.0], [0.08, 0.0, 0.0], 0.032)),
        ];
        Self { robot, gripper, link_shapes }
    }

    /// The kinematic model.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The gripper.
    pub fn gripper(&self) -> &GripperConfig {
        &self.gripper
    }

    /// How many of [`ArmBody::shapes`]' solids are the links'; the gripper's follow them.
    pub fn link_shape_count(&self) -> usize {
        self.link_shapes.len()
    }

    /// All solids in the world frame for joints `q` (one frame's angles) and a gripper
    /// opening `open` in [0, 1] (0 closed on the part, 1 fully open); `world_from_base`
    /// places the robot in the cell. The links' solids come first
    /// ([`ArmBody::link_shape_count`] of them), then the gripper's.
    ///
    /// # Panics
    /// If `q` does not hold [`JOINTS`](crate::JOINTS) angles.
    #[track_caller]
    pub fn shapes(&self, q: &[f64], open: f64, world_from_base: &Isometry3<f64>) -> Vec<Shape> {
        let q: &Joints = q.try_into().expect("one angle per joint of the robot");
        let frames: LinkFrames = self.robot.link_frames(q);
        let mut out: Vec<Shape> =
            self.link_shapes.iter().map(|(link, s)| s.transformed(&(world_from_base * frames.links[*link]))).collect();
        let g = &self.gripper;
        let tool = world_from_base * frames.tool0;
        out.push(Shape::Cuboid {
            pose: tool * Isometry3::translation(0.0, 0.0, g.body_length / 2.0),
            half: Vector3::new(g.body_width / 2.0, g.body_depth / 2.0, g.body_length / 2.0),
        });
        let gap = g.closed_gap + open.clamp(0.0, 1.0) * (g.open_gap - g.closed_gap);
        for side in [-1.0, 1.0] {
            let x = side * (gap / 2.0 + g.finger_thickness / 2.0);
            out.push(Shape::Cuboid {
                pose: tool * Isometry3::translation(x, 0.0, g.body_length + g.finger_length / 2.0),
                half: Vector3::new(g.finger_thickness / 2.0, g.finger_width / 2.0, g.finger_length / 2.0),
            });
        }
        out
    }
}
