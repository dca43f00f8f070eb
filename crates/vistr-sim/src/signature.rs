//! How large an attack's physical footprint is: the joint deviation and the silhouette change
//! it causes, frame by frame against the nominal cycle, without noise.

use rayon::prelude::*;

use crate::error::Result;
use crate::job::CyclePlan;
use crate::sim::Simulator;

/// The footprint of a replay attack of one severity over one noise-free cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct AttackSignature {
    /// Downward displacement of pick and place (cm).
    pub severity_cm: f64,
    /// Largest |executed − nominal| over joints and frames (deg).
    pub max_joint_deviation_deg: f64,
    /// The joint where it occurs (0 = S).
    pub max_joint: usize,
    /// Largest number of mask pixels that differ from the nominal frame.
    pub max_differing_pixels: usize,
    /// The frame (from the cycle start) where it occurs.
    pub max_pixels_frame: usize,
    /// Frames where at least one pixel differs.
    pub frames_with_difference: usize,
}

/// Compares a nominal cycle with the same cycle whose pick and place are lowered by
/// `severity_cm`, frame by frame at the configured frame rate, without noise or jitter.
///
/// # Errors
/// IK failures for the displaced poses.
pub fn attack_signature(sim: &Simulator, severity_cm: f64) -> Result<AttackSignature> {
    let cfg = sim.config();
    let robot = sim.body().robot();
    let d = severity_cm * 1e-2;
    let attacked = cfg.job.key_poses(robot, d, d)?;
    let nominal_plan = CyclePlan::new(sim.key_poses(), &cfg.job.timing, &[0.0; 3]);
    let attack_plan = CyclePlan::new(&attacked, &cfg.job.timing, &[0.0; 3]);
    let frames = (nominal_plan.duration_s() * cfg.fps).ceil() as usize;
    let per_frame: Vec<(f64, usize, usize)> = (0..frames)
        .into_par_iter()
        .map(|k| {
            let t = k as f64 / cfg.fps;
            let (qn, gn) = nominal_plan.eval(robot, t)?;
            let (qa, ga) = attack_plan.eval(robot, t)?;
            let (dev, joint) =
                (0..qn.len()).map(|j| ((qa[j] - qn[j]).abs(), j)).fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
            let pixels = sim.render_clean(&qn, gn).count_differing(&sim.render_clean(&qa, ga));
            Ok((dev, joint, pixels))
        })
        .collect::<Result<_>>()?;
    let (dev, joint, _) = per_frame.iter().copied().fold((0.0, 0, 0), |a, b| if b.0 > a.0 { b } else { a });
    let (max_pixels_frame, max_differing_pixels) = per_frame
        .iter()
        .enumerate()
        .map(|(k, p)| (k, p.2))
        .max_by_key(|&(k, p)| (p, std::cmp::Reverse(k)))
        .unwrap_or((0, 0));
    Ok(AttackSignature {
        severity_cm,
        max_joint_deviation_deg: dev.to_degrees(),
        max_joint: joint,
        max_differing_pixels,
        max_pixels_frame,
        frames_with_difference: per_frame.iter().filter(|p| p.2 > 0).count(),
    })
}
