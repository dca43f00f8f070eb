//! A contact sheet: frames across a nominal cycle beside the same phases of a replay attack.

use std::path::Path;

use image::{ImageFormat, Rgb, RgbImage};
use vistr_data::Mask;

use crate::error::{Result, SimError};
use crate::job::{CyclePlan, Phase};
use crate::sim::Simulator;

/// The phases shown, one column each (phase, fraction of the segment elapsed).
pub const PREVIEW_PHASES: [(Phase, f64); 8] = [
    (Phase::HomeHold, 0.5),
    (Phase::ToPick, 0.5),
    (Phase::DwellPick, 0.5),
    (Phase::Lift, 0.5),
    (Phase::Transfer, 0.5),
    (Phase::DwellPlace, 0.5),
    (Phase::Retreat, 0.5),
    (Phase::Return, 0.5),
];

/// What the contact sheet shows, per column.
#[derive(Clone, Debug, PartialEq)]
pub struct PreviewColumn {
    /// The phase.
    pub phase: Phase,
    /// Foreground pixels of the nominal frame.
    pub nominal_pixels: usize,
    /// Pixels that differ between the nominal and the attacked frame.
    pub differing_pixels: usize,
}

const BACKGROUND: Rgb<u8> = Rgb([0, 0, 0]);
const BOTH: Rgb<u8> = Rgb([235, 235, 235]);
const ONLY_ATTACK: Rgb<u8> = Rgb([230, 40, 40]);
const ONLY_NOMINAL: Rgb<u8> = Rgb([40, 200, 230]);
const SEPARATOR: Rgb<u8> = Rgb([90, 90, 90]);
const GAP: u32 = 4;

/// Severity (cm) of the attack shown by [`preview`].
pub const PREVIEW_SEVERITY_CM: f64 = 5.0;

/// Writes the contact sheet of `config` to `path`: a nominal cycle beside a 5 cm replay attack
/// (see [`write_preview`]).
///
/// # Errors
/// Invalid settings, IK failures, or [`SimError::Image`] if the file cannot be written.
pub fn preview(config: crate::config::SimConfig, path: &Path) -> Result<Vec<PreviewColumn>> {
    write_preview(&Simulator::new(config)?, PREVIEW_SEVERITY_CM, path)
}

/// Writes the contact sheet to `path` (PNG): the top row shows noise-free masks of a nominal
/// cycle at [`PREVIEW_PHASES`], the bottom row the same phases with the pick and place moved
/// down by `severity_cm` (white where both agree, red where only the attacked arm is, cyan
/// where only the nominal arm is). The whole frame is shown, so the border shows whether the
/// arm stays in view.
///
/// # Errors
/// IK failures for the displaced poses, [`SimError::Image`] if the file cannot be written.
pub fn write_preview(sim: &Simulator, severity_cm: f64, path: &Path) -> Result<Vec<PreviewColumn>> {
    let cfg = sim.config();
    let robot = sim.body().robot();
    let attacked = cfg.job.key_poses(robot, severity_cm * 1e-2, severity_cm * 1e-2)?;
    let none = [0.0; 3];
    let nominal_plan = CyclePlan::new(sim.key_poses(), &cfg.job.timing, &none);
    let attack_plan = CyclePlan::new(&attacked, &cfg.job.timing, &none);
    let (w, h) = (cfg.camera.intrinsics.width as u32, cfg.camera.intrinsics.height as u32);
    let cols = PREVIEW_PHASES.len() as u32;
    let mut img = RgbImage::from_pixel(cols * w + (cols + 1) * GAP, 2 * h + 3 * GAP, SEPARATOR);
    let mut out = Vec::new();
    for (i, &(phase, tau)) in PREVIEW_PHASES.iter().enumerate() {
        let seg = nominal_plan.segments().iter().position(|s| s.phase == phase).expect("every phase is in the cycle");
        let t = nominal_plan.time_of(seg, tau);
        let (qn, gn) = nominal_plan.eval(robot, t)?;
        let (qa, ga) = attack_plan.eval(robot, t)?;
        let (mn, ma): (Mask, Mask) = (sim.render_clean(&qn, gn), sim.render_clean(&qa, ga));
        let x0 = GAP + i as u32 * (w + GAP);
        for r in 0..h {
            for c in 0..w {
                let (n, a) = (mn.get(r as usize, c as usize), ma.get(r as usize, c as usize));
                img.put_pixel(x0 + c, GAP + r, if n { BOTH } else { BACKGROUND });
                let colour = match (n, a) {
                    (true, true) => BOTH,
                    (false, true) => ONLY_ATTACK,
                    (true, false) => ONLY_NOMINAL,
                    (false, false) => BACKGROUND,
                };
                img.put_pixel(x0 + c, 2 * GAP + h + r, colour);
            }
        }
        out.push(PreviewColumn { phase, nominal_pixels: mn.count_ones(), differing_pixels: mn.count_differing(&ma) });
    }
    let tmp = path.with_extension("png.tmp");
    let err = |source| SimError::Image { path: path.display().to_string(), source };
    img.save_with_format(&tmp, ImageFormat::Png).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(|e| err(image::ImageError::IoError(e)))?;
    Ok(out)
}
