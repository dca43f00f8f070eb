//! The built simulator: kinematic traces of runs (what the arm did and what the controller
//! reported) and their camera masks.

use nalgebra::Isometry3;
use vistr_data::{Angles, LabelMask, Mask};

use crate::attack::AttackSpec;
use crate::body::ArmBody;
use crate::camera::Camera;
use crate::config::{RunKindSpec, SimConfig};
use crate::error::{Result, SimError};
use crate::fault::{FaultFrames, FaultSpec, LossMode, garbage_mask};
use crate::job::{CyclePlan, KeyPoses};
use crate::labels::{GRIPPER_LABEL, MaskLabels, ROBOT_LABEL, WORKPIECE_LABEL, workpiece};
use crate::render::render;
use crate::robot::{JOINTS, Joints};
use crate::seed::{Stream, rng_for};
use crate::tracker;

/// A checked configuration with its robot, camera and solved key poses.
#[derive(Clone, Debug)]
pub struct Simulator {
    config: SimConfig,
    body: ArmBody,
    camera: Camera,
    world_from_base: Isometry3<f64>,
    nominal_keys: KeyPoses,
}

/// The joint streams of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunTrace {
    /// Run id.
    pub id: String,
    /// Frame timestamps (s from the run start).
    pub times_s: Vec<f64>,
    /// Angles the controller reports (rad), one frame per camera frame.
    pub reported: Angles,
    /// Angles the arm executed at the camera's exposure (rad), one frame per camera frame.
    pub truth: Angles,
    /// Gripper opening (0 closed, 1 open) per frame.
    pub grip: Vec<f64>,
    /// First frame of every cycle.
    pub cycle_start_frames: Vec<usize>,
    /// First attacked frame, for attack runs.
    pub onset_frame: Option<usize>,
    /// For replay attacks: the frame of the clean cycle whose reported angles frame `k` replays.
    pub replayed_from: Vec<Option<usize>>,
    /// The frames the recording keeps, in order: every frame, except those a
    /// [`FaultSpec::DroppedFrames`] fault drops. Recorded frame `i` is camera frame
    /// `recorded[i]`; every other field of the trace is indexed by camera frame.
    pub recorded: Vec<usize>,
    /// The run's fault, resolved to camera frames.
    pub fault: Option<FaultFrames>,
}

impl RunTrace {
    /// Number of camera frames (recorded or dropped).
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// The recorded number of camera frame `frame`: the number of recorded frames before it
    /// (its own number if it is recorded).
    pub fn recorded_number(&self, frame: usize) -> usize {
        self.recorded.partition_point(|&k| k < frame)
    }

    /// Whether the run has no frames.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }
}

impl Simulator {
    /// Checks the configuration and solves the taught key poses.
    ///
    /// # Errors
    /// [`SimError::InvalidConfig`] for bad settings, IK errors for unreachable key poses.
    pub fn new(config: SimConfig) -> Result<Self> {
        config.check()?;
        let body = ArmBody::gp8(config.gripper.clone());
        let camera = config.camera.build()?;
        let nominal_keys = config.job.key_poses(body.robot(), 0.0, 0.0)?;
        if config.masks.labels == MaskLabels::Palette
            && render(&[workpiece(config.job.pick_m)], &camera).count_ones() == 0
        {
            return Err(SimError::InvalidConfig {
                field: "masks.labels".into(),
                reason: "the workpiece at the pick position is outside the camera's view".into(),
            });
        }
        Ok(Self { config, body, camera, world_from_base: Isometry3::identity(), nominal_keys })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The robot and its body.
    pub fn body(&self) -> &ArmBody {
        &self.body
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The taught key poses.
    pub fn key_poses(&self) -> &KeyPoses {
        &self.nominal_keys
    }

    fn attack(&self, run: usize) -> Option<&AttackSpec> {
        match &self.config.runs[run].kind {
            RunKindSpec::Attack(a) => Some(a),
            RunKindSpec::Nominal { .. } => None,
        }
    }

    /// The cycle plans of run `run` (physical, including any attack displacement).
    fn plans(&self, run: usize, seed: u64) -> Result<Vec<CyclePlan>> {
        let spec = &self.config.runs[run];
        let timing = &self.config.job.timing;
        let holds = [timing.home_hold_s, timing.dwell_s, timing.dwell_s];
        (0..spec.cycles)
            .map(|c| {
                let (dp, dq) = self.attack(run).map_or((0.0, 0.0), |a| a.drops_m(c, spec.cycles));
                let keys = if dp == 0.0 && dq == 0.0 {
                    self.nominal_keys.clone()
                } else {
                    self.config.job.key_poses(self.body.robot(), dp, dq)?
                };
                let jitter = self.config.noise.hold_jitter(seed, run, c, self.config.fps, holds);
                Ok(CyclePlan::new(&keys, timing, &jitter))
            })
            .collect()
    }

    /// The joint streams of run `run` (index into the configuration's runs) for `seed`.
    ///
    /// # Errors
    /// IK failures on the attacked key poses or along a linear move.
    ///
    /// # Panics
    /// If `run` is not an index of the configuration's runs.
    #[track_caller]
    pub fn trace(&self, run: usize, seed: u64) -> Result<RunTrace> {
        assert!(run < self.config.runs.len(), "run index {run} out of range ({} runs)", self.config.runs.len());
        let fps = self.config.fps;
        let robot = self.body.robot();
        let plans = self.plans(run, seed)?;
        let mut starts = Vec::with_capacity(plans.len() + 1);
        let mut acc = 0.0;
        for p in &plans {
            starts.push(acc);
            acc += p.duration_s();
        }
        starts.push(acc);
        let total = acc;
        let motion = self.config.noise.motion_noise(seed, run);
        let cycle_at = |t: f64| starts.partition_point(|&s| s <= t).saturating_sub(1).min(plans.len() - 1);
        let executed = |t: f64| -> Result<(Joints, f64)> {
            let t = t.clamp(0.0, total);
            let c = cycle_at(t);
            let (q, grip) = plans[c].eval(robot, t - starts[c])?;
            let n = motion.at(t);
            Ok((std::array::from_fn(|j| q[j] + n[j]), grip))
        };
        let frames = (total * fps).ceil() as usize;
        let times_s: Vec<f64> = (0..frames).map(|k| k as f64 / fps).collect();
        let mut truth = Vec::with_capacity(frames);
        let mut grip = Vec::with_capacity(frames);
        let mut reported = Vec::with_capacity(frames);
        for (k, &t) in times_s.iter().enumerate() {
            let (q, g) = executed(t)?;
            truth.push(q);
            grip.push(g);
            let (dt, eps) = self.config.noise.encoder_noise(seed, run, k);
            let (qr, _) = executed(t + dt)?;
            reported.push(std::array::from_fn(|j| qr[j] + eps[j]));
        }
        let cycle_start_frames: Vec<usize> = starts[..plans.len()].iter().map(|&s| (s * fps).ceil() as usize).collect();
        let mut onset_frame = None;
        let mut replayed_from = vec![None; frames];
        if let Some(attack) = self.attack(run) {
            let onset_cycle = attack.onset_cycle();
            let onset = cycle_start_frames[onset_cycle];
            onset_frame = Some(onset);
            match attack {
                AttackSpec::Replay { .. } => {
                    // The attacker replays the last clean cycle, aligned by the phase of the job.
                    let rec = onset_cycle - 1;
                    let (first, last) = (cycle_start_frames[rec], cycle_start_frames[rec + 1] - 1);
                    let clean = reported.clone();
                    for k in onset..frames {
                        let t = times_s[k];
                        let c = cycle_at(t);
                        let (seg, tau) = plans[c].locate(t - starts[c]);
                        let t_rec = starts[rec] + plans[rec].time_of(seg, tau);
                        let src = ((t_rec * fps).round() as usize).clamp(first, last);
                        reported[k] = clean[src];
                        replayed_from[k] = Some(src);
                    }
                }
                AttackSpec::Injection { .. } | AttackSpec::Offset { .. } => {
                    for (k, rep) in reported.iter_mut().enumerate().skip(onset) {
                        let added = attack.added_rad(k, onset, frames).expect("an additive attack");
                        for (r, d) in rep.iter_mut().zip(added) {
                            if let Some(d) = d {
                                *r += d;
                            }
                        }
                    }
                }
            }
        }
        let fault = match &self.config.runs[run].fault {
            Some(f) => Some(f.frames(fps, frames, &format!("runs[{run}].fault"))?),
            None => None,
        };
        let mut recorded: Vec<usize> = (0..frames).collect();
        if let Some(FaultFrames { dropped, .. }) = &fault {
            recorded.retain(|&k| !dropped.iter().any(|&(first, n)| (first..first + n).contains(&k)));
        }
        let table = |frames: &[Joints]| Angles::from_frames(JOINTS, frames.iter().map(|q| &q[..]));
        Ok(RunTrace {
            id: self.config.runs[run].id.clone(),
            times_s,
            reported: table(&reported),
            truth: table(&truth),
            grip,
            cycle_start_frames,
            onset_frame,
            replayed_from,
            recorded,
            fault,
        })
    }

    /// The exact silhouette of the arm at joints `q` (one frame's angles) with gripper
    /// opening `grip`.
    ///
    /// # Panics
    /// If `q` does not hold [`JOINTS`] angles.
    #[track_caller]
    pub fn render_clean(&self, q: &[f64], grip: f64) -> Mask {
        render(&self.body.shapes(q, grip, &self.world_from_base), &self.camera)
    }

    /// The fault of run `run` and its frames in `trace`, if it covers camera frame `frame`.
    fn fault_at<'a>(&'a self, trace: &RunTrace, run: usize, frame: usize) -> Option<&'a FaultSpec> {
        let spec = self.config.runs[run].fault.as_ref()?;
        let frames = trace.fault.as_ref()?;
        (frames.onset..frames.end).contains(&frame).then_some(spec)
    }

    /// The camera mask of camera frame `frame` of a trace of run `run`: the silhouette as the
    /// camera saw it (knocked, occluded) with tracker noise, or what a tracker that lost the
    /// robot wrote.
    ///
    /// The steps, each seeded by (seed, run, frame) alone: render (with the knocked camera
    /// from a bump's onset), check the view, occlude, apply the single-frame tracker noise, the
    /// multi-frame tracker errors and flicker, and last replace the mask during a tracker loss.
    ///
    /// # Errors
    /// [`SimError::OutOfView`] if the robot's silhouette touches the image border.
    pub fn frame_mask(&self, trace: &RunTrace, run: usize, frame: usize, seed: u64) -> Result<Mask> {
        let fault = self.fault_at(trace, run, frame);
        let bumped = self.frame_camera(fault);
        let camera = bumped.as_ref().unwrap_or(&self.camera);
        let shapes = self.body.shapes(trace.truth.frame(frame), trace.grip[frame], &self.world_from_base);
        let mut mask = render(&shapes, camera);
        // Only the robot must stay in view: an occluder or garbage may well touch the border.
        if touches_border(&mask) {
            return Err(SimError::OutOfView { run: trace.id.clone(), frame });
        }
        let (h, w) = (mask.height(), mask.width());
        if let Some(occluder) = fault.and_then(|f| f.occluder_mask(trace.times_s[frame], h, w)) {
            let visible = Mask::from_fn(h, w, |r, c| mask.get(r, c) && !occluder.get(r, c));
            let leak_px = fault.map_or(0.0, FaultSpec::leak_px);
            mask = if leak_px > 0.0 {
                // The band of the occluder along the robot's visible edge joins the robot.
                let near = tracker::grow(&visible, leak_px.round().max(1.0) as usize);
                Mask::from_fn(h, w, |r, c| visible.get(r, c) || (occluder.get(r, c) && near.get(r, c)))
            } else {
                visible
            };
        }
        let mut rng = rng_for(seed, run, Stream::Mask, frame as u64);
        self.config.noise.mask.apply(&mut mask, &mut rng);
        tracker::apply(&self.config.noise.mask, &mut mask, &shapes, camera, seed, run, frame);
        match fault.and_then(FaultSpec::loss_mode) {
            Some(LossMode::Empty) => mask = Mask::new(h, w),
            Some(LossMode::Garbage) => {
                let mut layout = rng_for(seed, run, Stream::Fault, 0);
                let mut jitter = rng_for(seed, run, Stream::Fault, frame as u64 + 1);
                mask = garbage_mask(h, w, &mut layout, &mut jitter);
            }
            None => {}
        }
        Ok(mask)
    }

    /// The knocked camera of a bump fault covering the frame, if any.
    fn frame_camera(&self, fault: Option<&FaultSpec>) -> Option<Camera> {
        fault.and_then(FaultSpec::bump).map(|(shift, rotation)| self.camera.bumped(shift, rotation))
    }

    /// The labelled mask SAM-Track would write for camera frame `frame` (see
    /// [`MaskLabels::Palette`]): the robot's pixels are [`Simulator::frame_mask`]'s exactly,
    /// labelled [`GRIPPER_LABEL`] where the clean gripper is seen and [`ROBOT_LABEL`]
    /// elsewhere; the workpiece's visible pixels (not behind the robot or an occluder) are
    /// [`WORKPIECE_LABEL`]. A tracker that lost the robot still tracks the workpiece.
    ///
    /// # Errors
    /// As [`Simulator::frame_mask`].
    pub fn frame_labels(&self, trace: &RunTrace, run: usize, frame: usize, seed: u64) -> Result<LabelMask> {
        let robot = self.frame_mask(trace, run, frame, seed)?;
        let fault = self.fault_at(trace, run, frame);
        let bumped = self.frame_camera(fault);
        let camera = bumped.as_ref().unwrap_or(&self.camera);
        let (h, w) = (robot.height(), robot.width());
        let mut workpiece = render(&[workpiece(self.config.job.pick_m)], camera);
        if let Some(occluder) = fault.and_then(|f| f.occluder_mask(trace.times_s[frame], h, w)) {
            workpiece = Mask::from_fn(h, w, |r, c| workpiece.get(r, c) && !occluder.get(r, c));
        }
        let shapes = self.body.shapes(trace.truth.frame(frame), trace.grip[frame], &self.world_from_base);
        let gripper = render(&shapes[self.body.link_shape_count()..], camera);
        let mut labels = LabelMask::new(h, w);
        // The robot is above the workpiece: it hides it where they overlap.
        labels.paint(&workpiece, WORKPIECE_LABEL);
        labels.paint(&robot, ROBOT_LABEL);
        for (r, c) in gripper.iter_ones() {
            if robot.get(r, c) {
                labels.set(r, c, GRIPPER_LABEL);
            }
        }
        Ok(labels)
    }
}

/// Whether any foreground pixel lies in the first or last row or column.
pub(crate) fn touches_border(mask: &Mask) -> bool {
    let (h, w) = (mask.height(), mask.width());
    if mask.row_count_ones(0) > 0 || mask.row_count_ones(h - 1) > 0 {
        return true;
    }
    (0..h).any(|r| mask.get(r, 0) || mask.get(r, w - 1))
}
