//! The attacker who knows the detector: the largest false data that stays
//! silent (issue 16, item 4).
//!
//! **The attack.** The arm moves nominally; the attacker adds false data
//! `δ_t` (degrees) to the reported angles. The attacker is omniscient, the
//! worst case of the stealthy-attack literature (e.g. Mo & Sinopoli 2010):
//! every fitted part of the detector is known, and so is the camera's noise
//! on the attacked stretch, so whatever a weaker attacker hides is at most
//! what this one hides.
//!
//! **Silence.** An attack is *silent* on a stretch `[start, end)` of a
//! nominal recording if it adds no alarm there: the frames of the stretch
//! that alarm with `δ` added are a subset of those that alarm without it (a
//! nominal false alarm is not the attacker's doing). Both streams are fresh
//! [`DetectorStream`](vistr_detect::DetectorStream)s fed from the recording's first
//! frame, as `vistr detect` feeds a run; `δ` is zero before the stretch.
//!
//! **The envelope.** For a unit pattern (a [`Shape`]) and a stretch, `s*` is
//! the largest scale (degrees) whose false data `±s · pattern` is silent:
//! bisection on `s` for each sign, assuming silence is monotone in `s`, the
//! attacker taking the better sign. Both ends of the final bracket are
//! checked on a fresh stream of the attacked recording: its innovations must
//! be the search's, and accumulated as the detector accumulates them they
//! must add no alarm at `s*` and one just above.
//!
//! **Speed.** The bisection does not stream: along the whole stretch the
//! standardized innovations `u_t = (r_t − m̂_t)/sd_t` are recomputed from one
//! nominal pass and replayed through the detector's own
//! [`Accumulator`]. That is exact for the
//! phase-indexed model, whose prediction depends on the vision phase alone,
//! and exact up to rounding for the MVGP and i.i.d. models, whose one-step
//! predictive mean is linear in the cycle's earlier residuals (one stream of
//! the unit pattern gives `u_t(s) = u_t(0) + s b_t`). The replay also undoes
//! what the camera checks undo: at a camera fault the stream withdraws the
//! evidence of the last `guard_frames` tested frames (it restores the
//! accumulator from before them), and so does the replay, at the same
//! frames (the camera's verdicts come from the masks alone).
//! [`Recording::new`] checks that the replay reproduces the clean stream's
//! statistic on every frame, bit for bit; the checks at the bracket's ends
//! stream the attacked recording and compare its innovations with the
//! replay's.
//!
//! The tool displacement of the false data, `|FK(a_t + δ_t) − FK(a_t)|` at
//! the executed angles `a_t`, needs the robot's forward kinematics, which
//! this crate does not have: pass a [`Kinematics`].

mod error;

pub use error::{AttackProblem, Result, StealthError};

use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vistr_data::{Angles, Mask};

use vistr_detect::Detector;
use vistr_detect::FitDataError;
use vistr_detect::Residuals;
use vistr_detect::StateEstimator;
use vistr_detect::accumulate::Accumulator;
use vistr_detect::{FrameInput, FrameReport};

/// The robot's forward kinematics: the tool's position (metres) at joint
/// angles (radians, the detector's joint order).
pub trait Kinematics: Sync {
    /// The tool centre point at `angles`.
    fn tool_position(&self, angles: &[f64]) -> [f64; 3];
}

impl<F: Fn(&[f64]) -> [f64; 3] + Sync> Kinematics for F {
    fn tool_position(&self, angles: &[f64]) -> [f64; 3] {
        self(angles)
    }
}

/// One nominal recording as the search streams it: its inputs, the vision
/// estimates computed once, and the detector's verdict on the clean data.
///
/// The attack changes only the reported angles, and nothing the detector
/// reads from a mask depends on them: whether the frame is usable (its size,
/// foreground count and the camera's checks) and the vision estimate. So
/// the clean stream is run once on the real masks, and every later stream
/// runs on a copy of the detector without its camera checks, fed one shared
/// stand-in mask where the clean stream estimated the frame and an empty
/// mask where it did not (an hour of 480 x 640 masks would take 4 GB). That
/// copy must give the clean stream's innovations, and the replay of the
/// accumulator its statistic, bit for bit: they do up to the first frame
/// where the camera checks acted on the clean stream in a way the copy does
/// not reproduce (a re-registered camera, vision lost for long), and the
/// search refuses stretches that end after it ([`Recording::exact_frames`]).
/// A detector with an image channel, which reads the pixels, keeps every
/// mask and its camera checks.
pub struct Recording {
    id: String,
    /// The detector the search streams (see above).
    detector: Detector,
    joints: usize,
    times: Vec<f64>,
    /// Radians.
    reported: Angles,
    /// Radians (`truth.csv`).
    truth: Option<Angles>,
    /// Per frame; empty where the estimator refused the mask.
    estimates: Vec<Vec<f64>>,
    masks: Vec<Mask>,
    mask_of: Vec<u32>,
    /// The clean stream, per frame.
    baseline: Vec<Baseline>,
    /// Where the clean stream withdrew evidence: (fault frame, first withdrawn frame).
    rollbacks: Vec<(usize, usize)>,
    /// The stand-ins and the replay reproduce the clean stream on frames `..exact`.
    exact: usize,
    /// Why not beyond, if not.
    departure: Option<String>,
}

/// What the clean stream said about one frame.
#[derive(Clone, Debug)]
struct Baseline {
    /// Tested (not degraded).
    scored: bool,
    /// Estimated (the mask was usable).
    estimated: bool,
    /// The camera checks refused the frame.
    camera_fault: bool,
    alarm: bool,
    /// The image channel's part of the alarm (the attack does not change it).
    image_alarm: bool,
    /// The predictive mean and sd, radians; empty when not scored.
    mean: Vec<f64>,
    sd: Vec<f64>,
    /// `(r − m̂)/sd`, as the stream computes it.
    innovation: Vec<f64>,
    /// The tested statistic (NaN when not scored).
    statistic: f64,
    cycle: u64,
}

impl Recording {
    /// Estimates every mask once with the detector's estimator (after its
    /// clean-up), streams the clean recording through a fresh stream, and
    /// checks that the search's stand-ins reproduce it.
    ///
    /// `reported` and `truth` are in radians, one frame a timestamp.
    ///
    /// # Errors
    /// A mask that cannot be read, or inputs of the wrong lengths.
    pub fn new(
        detector: &Detector,
        id: impl Into<String>,
        times: Vec<f64>,
        reported: Angles,
        truth: Option<Angles>,
        masks: impl IntoIterator<Item = vistr_data::Result<Mask>>,
    ) -> Result<Self> {
        let id = id.into();
        let j = detector.joints();
        let frames = times.len();
        let invalid = |problem: AttackProblem| StealthError::Attack { run: id.clone(), problem };
        let fits = |a: &Angles| a.joints() == j && a.frames() == frames;
        if !fits(&reported) || truth.as_ref().is_some_and(|t| !fits(t)) {
            let values = |a: &Angles| a.as_slice().len();
            let (reported, truth) = (values(&reported), truth.as_ref().map_or(0, values));
            return Err(invalid(AttackProblem::Lengths { frames, reported, truth, joints: j }));
        }
        let parts = detector.parts();
        let keep_all = parts.image.is_some();
        let image = parts.image.as_ref().map(|c| c.threshold().clone());
        let mut cleaner = parts.cleanup.cleaner();
        let mut stream = detector.stream();
        let (mut masks_kept, mut mask_of) = (Vec::new(), Vec::with_capacity(frames));
        let (mut estimates, mut baseline) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
        let (mut stand_in, mut empty) = (None::<u32>, None::<u32>);
        for (t, mask) in masks.into_iter().enumerate() {
            let mask = mask?;
            if t >= frames {
                return Err(invalid(AttackProblem::MoreMasks { frames }));
            }
            let cleaned = (!parts.cleanup.is_none()).then(|| cleaner.push(&mask));
            let mut e = vec![0.0; j];
            let ok = parts.estimator.estimate_into(cleaned.as_ref().unwrap_or(&mask), &mut e).is_ok();
            estimates.push(if ok { e } else { Vec::new() });
            let input = FrameInput { mask: &mask, reported: reported.frame(t), time_s: times[t] };
            let report = stream.push_estimated(input, &estimates[t]);
            let image_alarm = match (&image, report.image_statistic) {
                (Some(threshold), Some(g)) => threshold.alarm(g),
                _ => false,
            };
            let b = baseline_of(&report, image_alarm);
            let slot = if keep_all {
                None
            } else if b.estimated {
                stand_in
            } else {
                empty
            };
            let k = match slot {
                Some(k) => k,
                None => {
                    let (h, w) = (mask.height(), mask.width());
                    masks_kept.push(if keep_all || b.estimated { mask } else { Mask::new(h, w) });
                    let k = (masks_kept.len() - 1) as u32;
                    if !keep_all {
                        *(if b.estimated { &mut stand_in } else { &mut empty }) = Some(k);
                    }
                    k
                }
            };
            mask_of.push(k);
            baseline.push(b);
        }
        if mask_of.len() != frames {
            return Err(invalid(AttackProblem::FewerMasks { masks: mask_of.len(), frames }));
        }
        let search_detector = if keep_all {
            detector.clone()
        } else {
            // The camera's checks read the pixels; their verdicts are in the stand-ins.
            Detector::from_parts(vistr_detect::DetectorParts { camera: None, ..parts.clone() })?
        };
        let mut recording = Self {
            id,
            detector: search_detector,
            joints: j,
            times,
            reported,
            truth,
            estimates,
            masks: masks_kept,
            mask_of,
            rollbacks: Vec::new(),
            baseline,
            exact: frames,
            departure: None,
        };
        let guard = parts.camera.as_ref().map_or(0, |c| c.settings.guard_frames);
        recording.rollbacks = rollbacks(&recording.baseline, guard);
        for (frame, why) in [recording.check_stand_ins()?, recording.check_replay()].into_iter().flatten() {
            if frame < recording.exact {
                (recording.exact, recording.departure) = (frame, Some(why));
            }
        }
        Ok(recording)
    }

    /// The search stands in for the detector exactly on frames `..exact_frames()`
    /// (all of them unless the camera checks acted on the clean stream).
    pub fn exact_frames(&self) -> usize {
        self.exact
    }

    /// How often the clean stream withdrew evidence at a camera fault (the replay does too).
    pub fn withdrawals(&self) -> usize {
        self.rollbacks.len()
    }

    /// Where and why the stand-ins or the replay depart from the clean stream, if they do.
    pub fn departure(&self) -> Option<&str> {
        self.departure.as_deref()
    }

    /// The detector the search streams: the one given to [`Recording::new`]
    /// (without its camera checks, for stand-in masks).
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// The run's id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Frames.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether it has no frames.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The first frame of every cycle as the detector tracked it on the clean
    /// stream (a fallback where the recording does not say where its cycles start).
    pub fn tracked_cycle_starts(&self) -> Vec<usize> {
        let mut starts = vec![0];
        for t in 1..self.len() {
            if self.baseline[t].cycle != self.baseline[t - 1].cycle {
                starts.push(t);
            }
        }
        starts
    }

    /// Alarms of the clean stream within `frames`.
    pub fn nominal_alarms(&self, frames: std::ops::Range<usize>) -> usize {
        self.baseline[frames].iter().filter(|b| b.alarm).count()
    }

    fn reported(&self, t: usize) -> &[f64] {
        self.reported.frame(t)
    }

    /// Pushes frame `t` with `reported` angles.
    fn push(&self, stream: &mut vistr_detect::DetectorStream, t: usize, reported: &[f64]) -> FrameReport {
        let input = FrameInput { mask: &self.masks[self.mask_of[t] as usize], reported, time_s: self.times[t] };
        stream.push_estimated(input, &self.estimates[t])
    }

    /// The first frame where the search's stream on the stand-ins does not
    /// give the clean stream's innovations, and why.
    fn check_stand_ins(&self) -> Result<Option<(usize, String)>> {
        let mut stream = self.detector.stream();
        for (t, b) in self.baseline.iter().enumerate() {
            let copy = baseline_of(&self.push(&mut stream, t, self.reported(t)), false);
            let same = copy.scored == b.scored
                && copy.estimated == b.estimated
                && copy.innovation.iter().zip(&b.innovation).all(|(x, y)| x.to_bits() == y.to_bits());
            if !same {
                return Ok(Some((
                    t,
                    format!(
                        "frame {t}: with stand-in masks and no camera checks the innovation is {:?}, on the real \
                         masks {:?}",
                        copy.innovation, b.innovation
                    ),
                )));
            }
        }
        Ok(None)
    }

    /// The first frame where replaying the detector's accumulator on the
    /// clean innovations does not give the stream's statistic: the fast
    /// search is the detector only before it.
    fn check_replay(&self) -> Option<(usize, String)> {
        let mut evidence = Evidence::new(self);
        for (t, b) in self.baseline.iter().enumerate() {
            let g = evidence.step(t, b.scored.then_some(&b.innovation[..]));
            // The same arithmetic in the same order: equal, not merely close.
            if let Some(g) = g
                && g.to_bits() != b.statistic.to_bits()
            {
                return Some((t, format!("frame {t}: the replayed accumulator gives {g}, the stream {}", b.statistic)));
            }
        }
        None
    }

    /// `δ` (degrees, stretch frames x `J`) as radians added to frame `t`'s reported angles.
    fn attacked(&self, t: usize, delta_rad: &[f64]) -> Vec<f64> {
        self.reported(t).iter().zip(delta_rad).map(|(a, d)| a + d).collect()
    }

    /// Streams the recording from its first frame to the stretch's end through
    /// a fresh stream of the search's detector, with `delta_deg` (degrees, one
    /// frame a stretch frame) added on the stretch, and accumulates the stream's own
    /// innovations as the detector does: the alarms it adds under `rule`
    /// (frames, or episodes; up to the first, with `first_only`).
    ///
    /// # Errors
    /// A `delta_deg` of the wrong length, or the stream's predictor failing.
    pub fn stream_check(
        &self,
        stretch: &Stretch,
        delta_deg: &Angles,
        rule: Silence,
        first_only: bool,
    ) -> Result<StreamCheck> {
        self.stream_innovations(stretch, delta_deg, rule, first_only, |_, _| {})
    }

    /// [`Recording::stream_check`], handing each stretch frame's innovation to `seen`.
    fn stream_innovations(
        &self,
        stretch: &Stretch,
        delta_deg: &Angles,
        rule: Silence,
        first_only: bool,
        mut seen: impl FnMut(usize, &[f64]),
    ) -> Result<StreamCheck> {
        let j = self.joints;
        if delta_deg.joints() != j || delta_deg.frames() != stretch.len() || stretch.end > self.len() {
            let problem =
                AttackProblem::FalseDataLength { frames: delta_deg.frames(), joints: j, stretch: stretch.len() };
            return Err(StealthError::Attack { run: self.id.clone(), problem });
        }
        let mut stream = self.detector.stream();
        let mut evidence = Evidence::new(self);
        let mut check = StreamCheck { added_alarms: 0, first_added: None, nominal_alarms: 0 };
        let start = stretch.start;
        let mut judge = Judge::new(rule, start, start > 0 && self.baseline[start - 1].alarm);
        for t in 0..stretch.end {
            let b = &self.baseline[t];
            if t < stretch.start {
                self.push(&mut stream, t, self.reported(t));
                evidence.step(t, b.scored.then_some(&b.innovation[..]));
                continue;
            }
            let i = t - stretch.start;
            let delta: Vec<f64> = delta_deg.frame(i).iter().map(|d| d.to_radians()).collect();
            let attacked = baseline_of(&self.push(&mut stream, t, &self.attacked(t, &delta)), false);
            if attacked.scored != b.scored {
                let problem = AttackProblem::TestedDiffers { frame: t };
                return Err(StealthError::Attack { run: self.id.clone(), problem });
            }
            let g = evidence.step(t, attacked.scored.then_some(&attacked.innovation[..]));
            if attacked.scored {
                seen(i, &attacked.innovation);
            }
            check.nominal_alarms += usize::from(b.alarm);
            let alarm = g.is_some_and(|g| self.detector.threshold().alarm(g)) || b.image_alarm;
            if judge.frame(t, alarm, b.alarm) && first_only {
                break;
            }
        }
        judge.finish();
        (check.added_alarms, check.first_added) = (judge.added, judge.first);
        Ok(check)
    }
}

/// Where the clean stream withdrew evidence: at the first frame of each
/// camera fault, the tested frames of the `guard` frames before it (the
/// detector keeps the accumulator from before the oldest tested frame that
/// is not `guard` frames older than the latest; `guard` 0: never).
fn rollbacks(baseline: &[Baseline], guard: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    if guard == 0 {
        return out;
    }
    let mut suspect: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    let mut in_fault = false;
    for (t, b) in baseline.iter().enumerate() {
        if b.camera_fault && !in_fault {
            if let Some(&first) = suspect.front() {
                out.push((t, first));
            }
            suspect.clear();
        }
        in_fault = b.camera_fault;
        if b.scored {
            while suspect.front().is_some_and(|&f| f + guard <= t) {
                suspect.pop_front();
            }
            suspect.push_back(t);
        }
    }
    out
}

/// The detector's accumulator replayed over a recording's frames, with the
/// clean stream's withdrawals.
#[derive(Clone)]
struct Evidence<'a> {
    recording: &'a Recording,
    accumulator: Accumulator,
    /// States before the frames a later withdrawal goes back to.
    saved: Vec<(usize, Accumulator)>,
    /// The next withdrawal.
    next: usize,
    contributions: Vec<f64>,
}

impl<'a> Evidence<'a> {
    fn new(recording: &'a Recording) -> Self {
        let j = recording.joints;
        Self {
            recording,
            accumulator: recording.detector.parts().accumulation.start(j),
            saved: Vec::new(),
            next: 0,
            contributions: vec![0.0; j],
        }
    }

    /// Frame `t` with its innovation (`None`: not tested); the statistic.
    fn step(&mut self, t: usize, innovation: Option<&[f64]>) -> Option<f64> {
        let rollbacks = &self.recording.rollbacks;
        while let Some(&(fault, first)) = rollbacks.get(self.next) {
            if fault > t {
                break;
            }
            if let Some(k) = self.saved.iter().position(|(f, _)| *f == first) {
                self.accumulator = self.saved.swap_remove(k).1;
            }
            self.next += 1;
        }
        let u = innovation?;
        if rollbacks[self.next..].iter().any(|&(_, first)| first == t) {
            self.saved.push((t, self.accumulator.clone()));
        }
        let d = &self.recording.detector;
        Some(self.accumulator.update(u, d.correlation_inverse(), &mut self.contributions))
    }
}

fn baseline_of(report: &FrameReport, image_alarm: bool) -> Baseline {
    let scored = report.statistic.is_some();
    let (residual, mean, sd) = match (&report.residual, &report.predictive_mean, &report.predictive_sd) {
        (Some(r), Some(m), Some(s)) if scored => (r.clone(), m.clone(), s.clone()),
        _ => (Vec::new(), Vec::new(), Vec::new()),
    };
    // The same arithmetic as the stream's standardization.
    let innovation = residual.iter().zip(&mean).zip(&sd).map(|((r, m), s)| (r - m) / s).collect();
    // The verdicts of the camera checks (`camera::CameraStream`), by name.
    let camera_fault = report.degraded.as_ref().is_some_and(|d| {
        matches!(d.tag(), "empty_mask" | "objects_absent" | "tracker_lost" | "occluded" | "camera_moved")
    });
    Baseline {
        scored,
        estimated: report.estimate.is_some(),
        camera_fault,
        alarm: report.alarm,
        image_alarm,
        mean,
        sd,
        innovation,
        statistic: report.statistic.unwrap_or(f64::NAN),
        cycle: report.cycle,
    }
}

/// What a real stream said about an attacked stretch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamCheck {
    /// Frames of the stretch that alarm with the false data but not without
    /// (under [`Silence::Episodes`], alarm episodes without a nominal alarm).
    pub added_alarms: usize,
    /// The first of them.
    pub first_added: Option<usize>,
    /// Frames of the stretch that alarm without the false data.
    pub nominal_alarms: usize,
}

impl StreamCheck {
    /// No alarm added.
    pub fn silent(&self) -> bool {
        self.added_alarms == 0
    }
}

/// The attacked frames `[start, end)` of a recording: `cycles` whole cycles
/// from cycle `first_cycle` on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stretch {
    /// The recording's index in the caller's list.
    pub recording: usize,
    /// The first attacked cycle of the recording (0-based).
    pub first_cycle: usize,
    /// Cycles attacked.
    pub cycles: usize,
    /// First attacked frame.
    pub start: usize,
    /// One past the last.
    pub end: usize,
}

impl Stretch {
    /// `cycles` cycles from `first_cycle`, given the first frame of every cycle
    /// of a recording of `frames` frames; `None` if the recording is too short.
    pub fn of_cycles(
        recording: usize,
        cycle_starts: &[usize],
        frames: usize,
        first_cycle: usize,
        cycles: usize,
    ) -> Option<Self> {
        let start = *cycle_starts.get(first_cycle)?;
        let last = first_cycle + cycles;
        let end = if last == cycle_starts.len() { frames } else { *cycle_starts.get(last)? };
        (cycles > 0 && end > start && end <= frames).then_some(Self { recording, first_cycle, cycles, start, end })
    }

    /// Attacked frames.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether no frame is attacked.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
}

/// A unit pattern of false data over a stretch; the attack is `s` times it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// (a) 1 degree on one joint, constant.
    Bias {
        /// The joint (0-based).
        joint: usize,
    },
    /// (b) from `1/n` of `direction` at the stretch's first frame to all of it
    /// at its last (`(i + 1)/n` at frame `i` of `n`, the simulator's ramp when
    /// the stretch ends the run).
    Ramp {
        /// A unit vector, degrees.
        direction: Vec<f64>,
    },
    /// (c) a constant offset along a unit vector (degrees).
    Constant {
        /// A unit vector, degrees.
        direction: Vec<f64>,
    },
    /// (d) `D_t w / ρ`: more false data where the detector's spread is wide.
    /// `D_t` is the clean stream's predictive sd at frame `t` (degrees; the
    /// phase model's `D(p_t)`, the attacker knowing the phase from the true
    /// motion), `w` a direction of the standardized innovations and `ρ` the
    /// root mean square of `‖D_t w‖` over the stretch, so the scale is the
    /// RMS size of `δ_t` in degrees.
    Phased {
        /// A unit vector in the standardized innovations' space.
        direction: Vec<f64>,
    },
}

impl Shape {
    /// Every shape for `detector`: a bias on each joint, the ramp and the
    /// constant offset along [`worst_direction`], the phase-shaped offset
    /// along [`standardized_worst_direction`].
    ///
    /// # Errors
    /// An eigendecomposition that fails.
    pub fn all(detector: &Detector) -> Result<Vec<Shape>> {
        let v = worst_direction(detector)?;
        let w = standardized_worst_direction(detector)?;
        let mut shapes: Vec<Shape> = (0..detector.joints()).map(|joint| Shape::Bias { joint }).collect();
        shapes.push(Shape::Ramp { direction: v.clone() });
        shapes.push(Shape::Constant { direction: v });
        shapes.push(Shape::Phased { direction: w });
        Ok(shapes)
    }

    /// A short name: `bias-<joint>`, `ramp`, `worst`, `phase-shaped`.
    pub fn name(&self, joints: &[String]) -> String {
        match self {
            Self::Bias { joint } => format!("bias-{}", joints.get(*joint).map_or("?", String::as_str)),
            Self::Ramp { .. } => "ramp".into(),
            Self::Constant { .. } => "worst".into(),
            Self::Phased { .. } => "phase-shaped".into(),
        }
    }

    /// Whether the false data is one constant vector over the stretch (what
    /// `vistr_sim::AttackSpec::Offset` with a step reproduces).
    pub fn is_constant(&self) -> bool {
        matches!(self, Self::Bias { .. } | Self::Constant { .. })
    }

    /// The unit pattern on the stretch's frames, degrees.
    ///
    /// # Errors
    /// A direction of the wrong length.
    pub fn unit(&self, recording: &Recording, stretch: &Stretch) -> Result<Angles> {
        let j = recording.joints;
        let n = stretch.len();
        let direction = match self {
            Self::Bias { joint } if *joint < j => None,
            Self::Ramp { direction } | Self::Constant { direction } | Self::Phased { direction }
                if direction.len() == j =>
            {
                Some(direction)
            }
            _ => {
                let problem = AttackProblem::Shape { shape: format!("{self:?}"), joints: j };
                return Err(StealthError::Attack { run: String::new(), problem });
            }
        };
        let mut out = vec![0.0; n * j];
        match self {
            Self::Bias { joint } => (0..n).for_each(|i| out[i * j + joint] = 1.0),
            Self::Constant { .. } => (0..n).for_each(|i| out[i * j..(i + 1) * j].copy_from_slice(direction.unwrap())),
            Self::Ramp { .. } => {
                for i in 0..n {
                    let f = (i + 1) as f64 / n as f64;
                    for (o, v) in out[i * j..(i + 1) * j].iter_mut().zip(direction.unwrap()) {
                        *o = f * v;
                    }
                }
            }
            Self::Phased { .. } => {
                let w = direction.unwrap();
                // The spread the attacker aims at; a frame the detector does
                // not test keeps the latest tested frame's (before the
                // stretch's first tested frame, that one's).
                let tested = |t: usize| Some(&recording.baseline[t]).filter(|b| b.scored).map(|b| &b.sd);
                let mut sd = (stretch.start..stretch.end).find_map(tested).cloned().unwrap_or_else(|| vec![1.0; j]);
                for i in 0..n {
                    if let Some(s) = tested(stretch.start + i) {
                        sd.clone_from(s);
                    }
                    for c in 0..j {
                        out[i * j + c] = sd[c].to_degrees() * w[c];
                    }
                }
                let rms = (out.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
                if rms > 0.0 {
                    out.iter_mut().for_each(|x| *x /= rms);
                }
            }
        }
        Ok(Angles::from_rows(j, out))
    }
}

/// `Q` (degrees⁻²): the detector's cost `vᵀ Q v` of a constant offset `v` per
/// tested frame, in squared standardized units. For the phase-indexed model
/// the mean over phases of `D(p)⁻¹ C⁻¹ D(p)⁻¹` (`D(p)` the per-joint
/// predictive sd in degrees); for the MVGP and the i.i.d. model `Σ⁻¹`, whose
/// per-frame factor `1/Ω̂_t` is a scalar that moves no direction (the MVGP's
/// predictive mean follows an offset by a scalar weight per frame, the same
/// for every joint, so the direction is still `Σ⁻¹`'s).
///
/// # Errors
/// A `Σ` that is not positive definite.
pub fn offset_cost(detector: &Detector) -> Result<Mat<f64>> {
    let j = detector.joints();
    let c_inv = detector.correlation_inverse();
    Ok(match &detector.parts().residuals {
        Residuals::Phase { model, .. } => {
            let p = model.phases();
            let mut q = Mat::<f64>::zeros(j, j);
            for phase in 0..p {
                let sd: Vec<f64> = model.sd(phase).iter().map(|s| s.to_degrees()).collect();
                for a in 0..j {
                    for b in 0..j {
                        q[(a, b)] += c_inv[a * j + b] / (sd[a] * sd[b]) / p as f64;
                    }
                }
            }
            q
        }
        _ => {
            let sigma = detector.sigma();
            let degrees = 180.0 / std::f64::consts::PI;
            let sigma_deg = Mat::from_fn(j, j, |a, b| sigma[(a, b)] * degrees * degrees);
            let factor =
                sigma_deg.llt(faer::Side::Lower).map_err(|_| FitDataError::NotPositiveDefinite { what: "Sigma" })?;
            faer::linalg::solvers::DenseSolveCore::inverse(&factor)
        }
    })
}

/// (c) The cheapest constant direction: the unit vector (degrees) that
/// minimises [`offset_cost`], its smallest eigenvector (sign: the largest
/// component positive).
///
/// # Errors
/// As [`offset_cost`], or an eigendecomposition that fails.
pub fn worst_direction(detector: &Detector) -> Result<Vec<f64>> {
    smallest_eigenvector(&offset_cost(detector)?)
}

/// (d) The cheapest direction of the standardized innovations: the
/// smallest eigenvector of `C⁻¹` (the largest of the correlation `C`).
///
/// # Errors
/// An eigendecomposition that fails.
pub fn standardized_worst_direction(detector: &Detector) -> Result<Vec<f64>> {
    let j = detector.joints();
    let c_inv = detector.correlation_inverse();
    smallest_eigenvector(&Mat::from_fn(j, j, |a, b| c_inv[a * j + b]))
}

/// `vᵀ Q v`.
pub fn quadratic_form(q: &Mat<f64>, v: &[f64]) -> f64 {
    let j = v.len();
    (0..j).map(|a| (0..j).map(|b| v[a] * q[(a, b)] * v[b]).sum::<f64>()).sum()
}

fn smallest_eigenvector(m: &Mat<f64>) -> Result<Vec<f64>> {
    let evd =
        m.self_adjoint_eigen(faer::Side::Lower).map_err(|_| FitDataError::NoEigendecomposition { what: "the cost" })?;
    // faer sorts the eigenvalues increasingly.
    let u = evd.U();
    let mut v: Vec<f64> = (0..m.nrows()).map(|i| u[(i, 0)]).collect();
    let largest = v.iter().copied().fold(0.0_f64, |a, x| if x.abs() > a.abs() { x } else { a });
    if largest < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
    Ok(v)
}

/// What "adds no alarm" means.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Silence {
    /// Every frame of the stretch that alarms with the false data alarms
    /// without it (the definition of the envelope).
    #[default]
    Frames,
    /// Every alarm episode (a run of consecutive alarming frames) of the
    /// stretch with the false data contains a frame that alarms without it:
    /// prolonging a nominal alarm is not an added alarm, a new episode is.
    Episodes,
}

/// The alarms an attack adds on `stretch` under `rule`, from each frame's
/// alarm with the false data (`attacked`) and without (`clean`), both
/// indexed from the recording's first frame: how many, and the first.
pub fn added_alarms(rule: Silence, stretch: &Stretch, attacked: &[bool], clean: &[bool]) -> (usize, Option<usize>) {
    let start = stretch.start;
    let mut judge = Judge::new(rule, start, start > 0 && clean.get(start - 1).copied().unwrap_or(false));
    for t in start..stretch.end.min(attacked.len()).min(clean.len()) {
        judge.frame(t, attacked[t], clean[t]);
    }
    judge.finish();
    (judge.added, judge.first)
}

/// Counts the alarms an attack adds on a stretch, frame by frame.
struct Judge {
    rule: Silence,
    /// The attacked stream's open alarm episode: its first frame, and whether
    /// it holds a clean alarm.
    episode: Option<(usize, bool)>,
    added: usize,
    first: Option<usize>,
}

impl Judge {
    /// Before the stretch's first frame, which alarmed (both streams alike) or not.
    fn new(rule: Silence, start: usize, alarm_before: bool) -> Self {
        let episode = alarm_before.then(|| (start.saturating_sub(1), true));
        Self { rule, episode, added: 0, first: None }
    }

    /// Frame `t`: whether it alarms with the false data and without; true
    /// once an alarm was added.
    fn frame(&mut self, t: usize, attacked: bool, clean: bool) -> bool {
        match self.rule {
            Silence::Frames => {
                if attacked && !clean {
                    self.add(t);
                }
            }
            Silence::Episodes => {
                if attacked {
                    self.episode.get_or_insert((t, false)).1 |= clean;
                } else {
                    self.close();
                }
            }
        }
        self.added > 0
    }

    /// After the stretch's last frame: an episode still open without a clean alarm is added.
    fn finish(&mut self) -> bool {
        self.close();
        self.added > 0
    }

    fn close(&mut self) {
        if let Some((start, false)) = self.episode.take() {
            self.add(start);
        }
    }

    fn add(&mut self, t: usize) {
        self.added += 1;
        self.first.get_or_insert(t);
    }
}

/// How the search runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchSettings {
    /// What silent means.
    pub silence: Silence,
    /// The bisection stops when the first scale that is not silent is within
    /// this factor of the last silent one (`hi ≤ lo (1 + tolerance)`).
    pub tolerance: f64,
    /// Scales are searched up to this (degrees); silent there is "unbounded".
    pub max_scale_deg: f64,
    /// Below this (degrees) a scale counts as 0.
    pub min_scale_deg: f64,
    /// Stream both ends of the final bracket through real streams.
    pub verify: bool,
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self { silence: Silence::Frames, tolerance: 0.002, max_scale_deg: 45.0, min_scale_deg: 1e-6, verify: true }
    }
}

/// The largest silent scale of one shape on one stretch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Silent {
    /// [`Shape::name`].
    pub shape_name: String,
    /// The shape.
    pub shape: Shape,
    /// The recording's id.
    pub recording: String,
    /// Where.
    pub stretch: Stretch,
    /// `s*` (degrees, ≥ 0): the false data is `sign · s* · unit`.
    pub scale_deg: f64,
    /// The attacker's better sign, ±1.
    pub sign: f64,
    /// The smallest scale found not silent (`None`: silent up to
    /// [`SearchSettings::max_scale_deg`]).
    pub caught_deg: Option<f64>,
    /// The false data's largest `|δ_tj|` over the stretch per joint, at `s*` (degrees).
    pub peak_deg: Vec<f64>,
    /// The largest `‖δ_t‖` over the stretch at `s*` (degrees).
    pub peak_norm_deg: f64,
    /// For constant shapes, the offset per joint at `s*` (degrees, signed),
    /// exactly the false data the search added.
    pub offsets_deg: Option<Vec<f64>>,
    /// `|FK(a_t + δ_t) − FK(a_t)|` over the stretch at `s*` (cm): largest, mean.
    pub tool_cm: Option<(f64, f64)>,
    /// Nominal alarms on the stretch (not the attacker's).
    pub nominal_alarms: usize,
    /// Real streams at both ends of the bracket, if asked for.
    pub verified: Option<Verified>,
}

/// Both ends of the bracket through real streams.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verified {
    /// At `s*`.
    pub at_scale: StreamCheck,
    /// At the smallest scale found not silent (streamed up to its first added alarm).
    pub at_caught: Option<StreamCheck>,
    /// The largest difference between the stream's standardized innovations
    /// at `s*` and the search's (0 for the phase-indexed model; rounding for
    /// the linear response of the MVGP).
    pub innovation_gap: f64,
}

/// The most the search's innovations may differ from a stream's.
const INNOVATION_TOLERANCE: f64 = 1e-9;

impl Verified {
    /// Silent at `s*`, caught just above it, and the search's innovations are the stream's.
    pub fn agrees(&self) -> bool {
        self.at_scale.silent()
            && self.at_caught.is_none_or(|c| !c.silent())
            && self.innovation_gap <= INNOVATION_TOLERANCE
    }
}

impl Silent {
    /// The false data at scale `scale_deg` (signed), degrees.
    pub fn delta_deg(unit: &Angles, scale_deg: f64) -> Angles {
        Angles::from_rows(unit.joints(), unit.as_slice().iter().map(|u| scale_deg * u).collect())
    }
}

/// The innovations of the attacked stretch as a function of the scale.
enum Response {
    /// The prediction does not depend on the reported angles (phase-indexed
    /// model): recompute `u_t` exactly as the stream does.
    Exact,
    /// `u_t(s) = u_t(0) + s b_t` (stretch frames x `J`): the predictive mean is
    /// linear in the residuals.
    Linear(Vec<f64>),
}

/// The fast silence predicate of one (recording, stretch, unit pattern).
struct Replay<'a> {
    detector: &'a Detector,
    recording: &'a Recording,
    stretch: Stretch,
    rule: Silence,
    /// The evidence after the clean frames before the stretch.
    start: Evidence<'a>,
    unit: Angles,
    response: Response,
}

impl<'a> Replay<'a> {
    fn new(recording: &'a Recording, stretch: Stretch, rule: Silence, unit: Angles) -> Result<Self> {
        let detector = &recording.detector;
        let j = recording.joints;
        let mut start = Evidence::new(recording);
        for (t, b) in recording.baseline[..stretch.start].iter().enumerate() {
            start.step(t, b.scored.then_some(&b.innovation[..]));
        }
        let response = match detector.parts().residuals {
            Residuals::Phase { .. } => Response::Exact,
            _ => {
                // One stream of the unit pattern gives the slope.
                let mut stream = detector.stream();
                let mut b = vec![0.0; stretch.len() * j];
                for t in 0..stretch.end {
                    if t < stretch.start {
                        recording.push(&mut stream, t, recording.reported(t));
                        continue;
                    }
                    let i = t - stretch.start;
                    let delta: Vec<f64> = unit.frame(i).iter().map(|d| d.to_radians()).collect();
                    let report = recording.push(&mut stream, t, &recording.attacked(t, &delta));
                    let base = &recording.baseline[t];
                    let attacked = baseline_of(&report, false);
                    if attacked.scored != base.scored {
                        let problem = AttackProblem::TestedDiffers { frame: t };
                        return Err(StealthError::Attack { run: recording.id.clone(), problem });
                    }
                    if base.scored {
                        for c in 0..j {
                            b[i * j + c] = attacked.innovation[c] - base.innovation[c];
                        }
                    }
                }
                Response::Linear(b)
            }
        };
        Ok(Self { detector, recording, stretch, rule, start, unit, response })
    }

    /// The innovation of stretch frame `i` at signed scale `scale`.
    fn innovation(&self, i: usize, scale: f64, out: &mut [f64]) {
        let j = self.recording.joints;
        let t = self.stretch.start + i;
        let b = &self.recording.baseline[t];
        match &self.response {
            Response::Exact => {
                let reported = self.recording.reported(t);
                let estimate = &self.recording.estimates[t];
                for c in 0..j {
                    // The stream's arithmetic: reported + δ, minus the estimate, standardized.
                    let a = reported[c] + (scale * self.unit.frame(i)[c]).to_radians();
                    out[c] = ((a - estimate[c]) - b.mean[c]) / b.sd[c];
                }
            }
            Response::Linear(slope) => {
                for c in 0..j {
                    out[c] = b.innovation[c] + scale * slope[i * j + c];
                }
            }
        }
    }

    /// The first frame where the attack at `scale` adds an alarm.
    fn first_added(&self, scale: f64) -> Option<usize> {
        let j = self.recording.joints;
        let mut evidence = self.start.clone();
        let mut u = vec![0.0; j];
        let start = self.stretch.start;
        let baseline = &self.recording.baseline;
        let mut judge = Judge::new(self.rule, start, start > 0 && baseline[start - 1].alarm);
        for i in 0..self.stretch.len() {
            let t = start + i;
            let b = &baseline[t];
            if b.scored {
                self.innovation(i, scale, &mut u);
            }
            let g = evidence.step(t, b.scored.then_some(&u[..]));
            let alarm = g.is_some_and(|g| self.detector.threshold().alarm(g)) || b.image_alarm;
            if judge.frame(t, alarm, b.alarm) {
                return judge.first;
            }
        }
        judge.finish();
        judge.first
    }

    fn silent(&self, scale: f64) -> bool {
        self.first_added(scale).is_none()
    }

    /// A first guess: the scale whose mean standardized shift is 1.
    fn guess(&self) -> f64 {
        let j = self.recording.joints;
        let c_inv = self.detector.correlation_inverse();
        let (mut sum, mut n) = (0.0, 0usize);
        let (mut u0, mut u1, mut d) = (vec![0.0; j], vec![0.0; j], vec![0.0; j]);
        for i in 0..self.stretch.len() {
            if !self.recording.baseline[self.stretch.start + i].scored {
                continue;
            }
            self.innovation(i, 0.0, &mut u0);
            self.innovation(i, 1.0, &mut u1);
            d.iter_mut().enumerate().for_each(|(c, x)| *x = u1[c] - u0[c]);
            sum += (0..j).map(|a| d[a] * (0..j).map(|b| c_inv[a * j + b] * d[b]).sum::<f64>()).sum::<f64>();
            n += 1;
        }
        if n == 0 || sum <= 0.0 { 1.0 } else { 1.0 / (sum / n as f64).sqrt() }
    }

    /// The largest silent scale along `sign`, and the smallest caught one.
    fn bisect(&self, sign: f64, settings: &SearchSettings) -> (f64, Option<f64>) {
        let silent = |s: f64| self.silent(sign * s);
        let (min, max) = (settings.min_scale_deg, settings.max_scale_deg);
        let mut g = self.guess().clamp(min, max);
        let (mut lo, mut hi);
        if silent(g) {
            lo = g;
            loop {
                if lo >= max {
                    return (max, None);
                }
                g = (lo * 2.0).min(max);
                if silent(g) {
                    lo = g;
                } else {
                    hi = g;
                    break;
                }
            }
        } else {
            hi = g;
            loop {
                if hi <= min {
                    return (0.0, Some(hi));
                }
                g = (hi / 2.0).max(min);
                if silent(g) {
                    lo = g;
                    break;
                }
                hi = g;
            }
        }
        while hi > lo * (1.0 + settings.tolerance) {
            let mid = (lo * hi).sqrt();
            if silent(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (lo, Some(hi))
    }
}

/// `s*` of `shape` on `stretch` of `recording`: bisection for each sign on the
/// replayed innovations, both ends checked by real streams when
/// [`SearchSettings::verify`] is set, and the false data's size at `s*`.
///
/// # Errors
/// A shape or stretch that does not fit the recording; a stream that fails.
pub fn search(
    recording: &Recording,
    stretch: &Stretch,
    shape: &Shape,
    settings: &SearchSettings,
    kinematics: Option<&dyn Kinematics>,
) -> Result<Silent> {
    if stretch.is_empty() || stretch.end > recording.len() {
        let problem = AttackProblem::StretchOutside { start: stretch.start, end: stretch.end, frames: recording.len() };
        return Err(StealthError::Attack { run: recording.id.clone(), problem });
    }
    if stretch.end > recording.exact {
        let departure = recording.departure.clone().unwrap_or_default();
        let problem = AttackProblem::StretchPastExact { start: stretch.start, end: stretch.end, departure };
        return Err(StealthError::Attack { run: recording.id.clone(), problem });
    }
    let j = recording.joints;
    let unit = shape.unit(recording, stretch)?;
    let replay = Replay::new(recording, *stretch, settings.silence, unit)?;
    let (plus, minus) = (replay.bisect(1.0, settings), replay.bisect(-1.0, settings));
    let (sign, (scale, caught)) = if minus.0 > plus.0 { (-1.0, minus) } else { (1.0, plus) };
    let delta = Silent::delta_deg(&replay.unit, sign * scale);
    let verified = if settings.verify {
        let (mut gap, mut u) = (0.0_f64, vec![0.0; j]);
        let at_scale = recording.stream_innovations(stretch, &delta, settings.silence, false, |i, streamed| {
            replay.innovation(i, sign * scale, &mut u);
            for (a, b) in streamed.iter().zip(&u) {
                gap = gap.max((a - b).abs());
            }
        })?;
        let at_caught = match caught {
            // One added alarm is enough to be caught.
            Some(c) => Some(recording.stream_check(
                stretch,
                &Silent::delta_deg(&replay.unit, sign * c),
                settings.silence,
                true,
            )?),
            None => None,
        };
        Some(Verified { at_scale, at_caught, innovation_gap: gap })
    } else {
        None
    };
    let n = stretch.len();
    let mut peak = vec![0.0_f64; j];
    let mut peak_norm = 0.0_f64;
    for i in 0..n {
        let row = delta.frame(i);
        for (p, d) in peak.iter_mut().zip(row) {
            *p = p.max(d.abs());
        }
        peak_norm = peak_norm.max(row.iter().map(|d| d * d).sum::<f64>().sqrt());
    }
    let tool_cm = match (kinematics, &recording.truth) {
        (Some(k), Some(truth)) => {
            let (mut largest, mut sum) = (0.0_f64, 0.0);
            for i in 0..n {
                let t = stretch.start + i;
                let a = truth.frame(t);
                let moved: Vec<f64> = a.iter().zip(delta.frame(i)).map(|(x, d)| x + d.to_radians()).collect();
                let (p, q) = (k.tool_position(a), k.tool_position(&moved));
                let d = 100.0 * ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                largest = largest.max(d);
                sum += d;
            }
            Some((largest, sum / n as f64))
        }
        _ => None,
    };
    Ok(Silent {
        shape_name: shape.name(&recording.detector.info().joints),
        shape: shape.clone(),
        recording: recording.id.clone(),
        stretch: *stretch,
        scale_deg: scale,
        sign,
        caught_deg: caught,
        peak_deg: peak,
        peak_norm_deg: peak_norm,
        offsets_deg: shape.is_constant().then(|| delta.frame(0).to_vec()),
        tool_cm,
        nominal_alarms: recording.nominal_alarms(stretch.start..stretch.end),
        verified,
    })
}

/// [`search`] for every (stretch, shape), in parallel.
///
/// # Errors
/// The first search that fails.
pub fn search_all(
    recordings: &[Recording],
    stretches: &[Stretch],
    shapes: &[Shape],
    settings: &SearchSettings,
    kinematics: Option<&dyn Kinematics>,
) -> Result<Vec<Silent>> {
    let jobs: Vec<(&Stretch, &Shape)> = stretches.iter().flat_map(|s| shapes.iter().map(move |h| (s, h))).collect();
    jobs.par_iter()
        .map(|(stretch, shape)| {
            let recording = recordings.get(stretch.recording).ok_or_else(|| StealthError::Attack {
                run: String::new(),
                problem: AttackProblem::NoSuchRecording { index: stretch.recording, recordings: recordings.len() },
            })?;
            search(recording, stretch, shape, settings, kinematics)
        })
        .collect()
}

/// Median, smallest and largest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// The median (the mean of the middle two for an even count).
    pub median: f64,
    /// The smallest.
    pub min: f64,
    /// The largest.
    pub max: f64,
}

impl Spread {
    /// Of `values`; `None` if empty.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
        Some(Self { median, min: v[0], max: v[n - 1] })
    }
}

/// The envelope of one shape over the stretches of one length.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// [`Shape::name`].
    pub shape: String,
    /// Cycles per stretch.
    pub cycles: usize,
    /// Stretches searched.
    pub stretches: usize,
    /// `s*`, degrees.
    pub scale_deg: Spread,
    /// Per joint, the peak `|δ_j|` at `s*`, degrees.
    pub peak_deg: Vec<Spread>,
    /// The peak `‖δ_t‖` at `s*`, degrees.
    pub peak_norm_deg: Spread,
    /// The largest tool displacement over each stretch, cm.
    pub tool_max_cm: Option<Spread>,
    /// The mean tool displacement over each stretch, cm.
    pub tool_mean_cm: Option<Spread>,
    /// Stretches silent up to the largest scale searched.
    pub unbounded: usize,
    /// Stretches whose real streams agreed (silent at `s*`, caught above), of those verified.
    pub verified: (usize, usize),
}

/// The envelopes of `found`, by shape (in the order first seen) and stretch length.
pub fn envelopes(found: &[Silent]) -> Vec<Envelope> {
    let mut keys: Vec<(String, usize)> = Vec::new();
    for f in found {
        let key = (f.shape_name.clone(), f.stretch.cycles);
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    keys.sort_by_key(|k| k.1);
    // Stable: shapes stay in their order within each length.
    keys.into_iter()
        .filter_map(|(shape, cycles)| {
            let group: Vec<&Silent> =
                found.iter().filter(|f| f.shape_name == shape && f.stretch.cycles == cycles).collect();
            let j = group.first()?.peak_deg.len();
            let verified: Vec<&Verified> = group.iter().filter_map(|f| f.verified.as_ref()).collect();
            Some(Envelope {
                shape,
                cycles,
                stretches: group.len(),
                scale_deg: Spread::of(group.iter().map(|f| f.scale_deg))?,
                peak_deg: (0..j).filter_map(|c| Spread::of(group.iter().map(|f| f.peak_deg[c]))).collect(),
                peak_norm_deg: Spread::of(group.iter().map(|f| f.peak_norm_deg))?,
                tool_max_cm: Spread::of(group.iter().filter_map(|f| f.tool_cm.map(|t| t.0))),
                tool_mean_cm: Spread::of(group.iter().filter_map(|f| f.tool_cm.map(|t| t.1))),
                unbounded: group.iter().filter(|f| f.caught_deg.is_none()).count(),
                verified: (verified.iter().filter(|v| v.agrees()).count(), verified.len()),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Added alarms under `rule` of attacked against clean alarm sequences on a stretch from frame 1.
    fn judge(rule: Silence, before: bool, attacked: &[u8], clean: &[u8]) -> (usize, Option<usize>) {
        let mut j = Judge::new(rule, 1, before);
        for (i, (&a, &c)) in attacked.iter().zip(clean).enumerate() {
            j.frame(1 + i, a == 1, c == 1);
        }
        j.finish();
        (j.added, j.first)
    }

    #[test]
    fn prolonging_a_nominal_alarm_adds_a_frame_but_not_an_episode() {
        let (attacked, clean) = ([0, 1, 1, 1, 0], [0, 1, 1, 0, 0]);
        assert_eq!(judge(Silence::Frames, false, &attacked, &clean), (1, Some(4)));
        assert_eq!(judge(Silence::Episodes, false, &attacked, &clean), (0, None));
        // Starting an alarm early is prolonging it too.
        assert_eq!(judge(Silence::Episodes, false, &[1, 1, 1, 0, 0], &clean), (0, None));
    }

    #[test]
    fn a_new_episode_is_added_and_an_episode_carried_into_the_stretch_is_not() {
        let clean = [0, 0, 1, 0, 0];
        assert_eq!(judge(Silence::Episodes, false, &[1, 0, 1, 0, 1], &clean), (2, Some(1)));
        // The clean stream alarmed on the frame before the stretch: the
        // attacked stream's first episode continues that one.
        assert_eq!(judge(Silence::Episodes, true, &[1, 1, 0, 0, 0], &[0; 5]), (0, None));
        assert_eq!(judge(Silence::Episodes, false, &[1, 1, 0, 0, 0], &[0; 5]), (1, Some(1)));
        assert_eq!(judge(Silence::Frames, true, &[1, 1, 0, 0, 0], &[0; 5]), (2, Some(1)));
    }
}
