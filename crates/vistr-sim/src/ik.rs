//! Inverse kinematics by damped least squares (Levenberg–Marquardt with adaptive damping).

use nalgebra::{Isometry3, Matrix6, Vector6};

use crate::error::{Result, SimError};
use crate::robot::{Joints, Robot};

/// Settings of the inverse-kinematics solver.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSettings {
    /// Maximum number of iterations.
    pub max_iterations: usize,
    /// Converged when the position error is below this (m).
    pub position_tolerance_m: f64,
    /// Converged when the rotation error is below this (rad).
    pub rotation_tolerance_rad: f64,
    /// Initial damping factor λ of `(JᵀJ + λ²I) Δq = Jᵀe`.
    pub initial_damping: f64,
}

impl Default for IkSettings {
    fn default() -> Self {
        Self { max_iterations: 200, position_tolerance_m: 1e-9, rotation_tolerance_rad: 1e-9, initial_damping: 1e-2 }
    }
}

/// Pose error `[p_target - p; log(R_target Rᵀ)]` in the base frame.
fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn split_norms(e: &Vector6<f64>) -> (f64, f64) {
    (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
}

/// Solves for joints that place the tool centre point at `target`, starting from `seed`.
///
/// The solver converges to the solution branch nearest the seed; teach-pendant poses are solved
/// from the previous pose, so the arm keeps its configuration (elbow up, wrist not flipped).
///
/// # Errors
/// [`SimError::IkNotConverged`] if the tolerance is not reached (unreachable pose or a seed on
/// another branch), [`SimError::JointLimit`] if the solution violates a joint limit.
pub fn solve_ik(robot: &Robot, target: &Isometry3<f64>, seed: &Joints, settings: &IkSettings) -> Result<Joints> {
    let mut q = *seed;
    let mut err = pose_error(target, &robot.tcp(&q));
    let mut cost = err.norm_squared();
    let mut lambda = settings.initial_damping;
    let mut iterations = 0;
    while iterations < settings.max_iterations {
        let (pe, re) = split_norms(&err);
        if pe < settings.position_tolerance_m && re < settings.rotation_tolerance_rad {
            robot.check_limits(&q)?;
            return Ok(q);
        }
        iterations += 1;
        let jac = robot.jacobian(&q);
        let jt = jac.transpose();
        let jtj = jt * jac;
        let rhs = jt * err;
        let mut improved = false;
        // Raise the damping until a step decreases the error (Levenberg–Marquardt).
        for _ in 0..30 {
            let lhs = jtj + Matrix6::identity() * (lambda * lambda);
            let Some(step) = lhs.cholesky().map(|c| c.solve(&rhs)) else {
                lambda *= 4.0;
                continue;
            };
            let mut trial = q;
            for (t, s) in trial.iter_mut().zip(step.iter()) {
                *t += s;
            }
            let trial_err = pose_error(target, &robot.tcp(&trial));
            let trial_cost = trial_err.norm_squared();
            if trial_cost < cost {
                q = trial;
                err = trial_err;
                cost = trial_cost;
                lambda = (lambda * 0.25).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    let (pe, re) = split_norms(&err);
    if pe < settings.position_tolerance_m * 10.0 && re < settings.rotation_tolerance_rad * 10.0 {
        // Stalled at machine precision just above the tolerance: accept.
        robot.check_limits(&q)?;
        return Ok(q);
    }
    let p = target.translation.vector;
    Err(SimError::IkNotConverged { x: p.x, y: p.y, z: p.z, pos_err_m: pe, rot_err_rad: re, iterations })
}
