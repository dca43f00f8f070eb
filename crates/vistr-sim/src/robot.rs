//! Kinematic model of the Yaskawa Motoman GP8: joint table, limits, forward kinematics and the
//! geometric Jacobian.
//!
//! The chain follows Yaskawa's own ROS description (`motoman_gp8_support/urdf/gp8_macro.xacro`
//! in `Yaskawa-Global/motoman_ros2_support_packages`); see `docs/simulator.md` for the table.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, UnitVector3, Vector3};

use crate::error::{Result, SimError};

/// Number of joints of the arm.
pub const JOINTS: usize = 6;

/// A joint-space configuration in radians, in the order S, L, U, R, B, T.
pub type Joints = [f64; JOINTS];

/// One revolute joint of a URDF-style chain.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    /// Yaskawa's axis letter (S, L, U, R, B, T), lower case.
    pub name: &'static str,
    /// Offset of this joint's frame from the previous link frame (m), before the rotation.
    pub origin: Vector3<f64>,
    /// Rotation axis in the joint frame.
    pub axis: UnitVector3<f64>,
    /// Lower joint limit (rad).
    pub lower: f64,
    /// Upper joint limit (rad).
    pub upper: f64,
}

/// The arm: a chain of six revolute joints, the flange offset and the mounted tool.
#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    joints: [JointSpec; JOINTS],
    /// link_6 -> flange.
    flange: Isometry3<f64>,
    /// flange -> tool0 (the ROS-Industrial all-zeros tool frame, z out of the flange).
    tool0: Isometry3<f64>,
    /// tool0 -> tool centre point.
    tcp: Isometry3<f64>,
}

/// Frames of all links for one configuration.
#[derive(Clone, Debug)]
pub struct LinkFrames {
    /// `links[0]` is the robot base frame, `links[i]` the frame of link `i` (after joint `i`).
    pub links: [Isometry3<f64>; JOINTS + 1],
    /// The tool0 frame (z out of the flange).
    pub tool0: Isometry3<f64>,
    /// The tool centre point.
    pub tcp: Isometry3<f64>,
}

fn joint(name: &'static str, origin: [f64; 3], axis: [f64; 3], lower_deg: f64, upper_deg: f64) -> JointSpec {
    JointSpec {
        name,
        origin: Vector3::from(origin),
        axis: UnitVector3::new_normalize(Vector3::from(axis)),
        lower: lower_deg.to_radians(),
        upper: upper_deg.to_radians(),
    }
}

impl Robot {
    /// The Yaskawa GP8 with the tool centre point `tcp_offset_m` along tool0's z axis.
    pub fn gp8(tcp_offset_m: f64) -> Self {
        Self {
            joints: [
                joint("s", [0.0, 0.0, 0.330], [0.0, 0.0, 1.0], -170.0, 170.0),
                joint("l", [0.040, 0.0, 0.0], [0.0, 1.0, 0.0], -65.0, 145.0),
                joint("u", [0.0, 0.0, 0.345], [0.0, -1.0, 0.0], -70.0, 190.0),
                joint("r", [0.340, 0.0, 0.040], [-1.0, 0.0, 0.0], -190.0, 190.0),
                joint("b", [0.0, 0.0, 0.0], [0.0, -1.0, 0.0], -135.0, 135.0),
                joint("t", [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0], -360.0, 360.0),
            ],
            flange: Isometry3::translation(0.080, 0.0, 0.0),
            tool0: Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, -std::f64::consts::FRAC_PI_2, 0.0),
            ),
            tcp: Isometry3::translation(0.0, 0.0, tcp_offset_m),
        }
    }

    /// The joint table.
    pub fn joints(&self) -> &[JointSpec; JOINTS] {
        &self.joints
    }

    /// Joint names in order (`s`, `l`, `u`, `r`, `b`, `t`).
    pub fn joint_names(&self) -> [&'static str; JOINTS] {
        self.joints.each_ref().map(|j| j.name)
    }

    /// Checks that every angle lies within its joint's limits.
    ///
    /// # Errors
    /// [`SimError::JointLimit`] naming the first joint outside its range.
    pub fn check_limits(&self, q: &Joints) -> Result<()> {
        for (spec, &v) in self.joints.iter().zip(q) {
            if !(spec.lower..=spec.upper).contains(&v) {
                return Err(SimError::JointLimit {
                    joint: spec.name,
                    value_deg: v.to_degrees(),
                    lower_deg: spec.lower.to_degrees(),
                    upper_deg: spec.upper.to_degrees(),
                });
            }
        }
        Ok(())
    }

    /// Forward kinematics: the frame of every link, tool0 and the tool centre point, in the robot
    /// base frame.
    pub fn link_frames(&self, q: &Joints) -> LinkFrames {
        let mut links = [Isometry3::identity(); JOINTS + 1];
        for (i, (spec, &angle)) in self.joints.iter().zip(q).enumerate() {
            let local = Isometry3::from_parts(
                Translation3::from(spec.origin),
                UnitQuaternion::from_axis_angle(&spec.axis, angle),
            );
            links[i + 1] = links[i] * local;
        }
        let tool0 = links[JOINTS] * self.flange * self.tool0;
        LinkFrames { links, tool0, tcp: tool0 * self.tcp }
    }

    /// The tool centre point pose in the base frame.
    pub fn tcp(&self, q: &Joints) -> Isometry3<f64> {
        self.link_frames(q).tcp
    }

    /// The geometric Jacobian of the tool centre point: rows 0..3 linear velocity (m/rad), rows
    /// 3..6 angular velocity, both in the base frame.
    pub fn jacobian(&self, q: &Joints) -> Matrix6<f64> {
        let frames = self.link_frames(q);
        let p_tcp: Point3<f64> = frames.tcp.translation.vector.into();
        let mut jac = Matrix6::zeros();
        for (i, spec) in self.joints.iter().enumerate() {
            // Joint i rotates about its axis expressed in the frame of link i+1 (the axis is
            // invariant under its own rotation), located at that frame's origin.
            let frame = &frames.links[i + 1];
            let axis = frame.rotation * spec.axis.into_inner();
            let origin: Point3<f64> = frame.translation.vector.into();
            let lin = axis.cross(&(p_tcp - origin));
            for r in 0..3 {
                jac[(r, i)] = lin[r];
                jac[(r + 3, i)] = axis[r];
            }
        }
        jac
    }
}
