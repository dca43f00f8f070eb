//! The online stream: one camera + controller pair, a frame in and its report out.
//!
//! A frame goes through five steps, in order: *validate* (its timestamp, the mask's size,
//! the camera's view, the reported angles), *estimate* (the mask cleaned and, for a bumped
//! camera, moved back; the estimator's angles), *score* (the residual against the one-step
//! predictive at the frame's phase), *accumulate* (the statistic the threshold tests) and
//! *fuse* (with the image channel, when the detector has one). Whatever the stream must
//! remember between frames is in one serializable state, so that a stream can be
//! checkpointed and resumed exactly (`crate::checkpoint`).

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use vistr_data::{Mask, MaskCleaner};

use crate::accumulate::Accumulator;
use crate::camera::{CameraStream, registration_spread};
use crate::cycle::CycleTracker;
use crate::detector::{Detector, DetectorParts, PhaseSource};
use crate::estimator::{Estimator, StateEstimator};
use crate::frame::{Degradation, FrameInput, FrameReport};
use crate::image_channel::ImageStream;
use crate::phase::PhaseTracker;
use crate::predictor::{ResidualPredictor, standardized};
use crate::recent::Recent;

/// After the phase tracker lost the phase, it is not known well enough to check the
/// foreground count against it until this many frames with a vision estimate have passed.
const PHASE_RELOCK_FRAMES: usize = 15;

/// Gaps longer than this many cycles restart the cycle tracking at the
/// frame after the gap instead of stepping through every lost frame.
const MAX_GAP_CYCLES: u64 = 10;

/// The online detector for one camera + controller stream.
///
/// Feed frames in order with [`DetectorStream::push`]; each returns its
/// [`FrameReport`] at once. Memory is fixed when the stream is created. The stream owns
/// a handle on its [`Detector`] and is `Send`: it can move to the thread (or the
/// process, through [`DetectorStream::checkpoint`]) that serves its cell.
#[derive(Debug)]
pub struct DetectorStream {
    detector: Detector,
    /// The residual model's predictor (its state is saved in [`StreamState`]'s checkpoint).
    predictor: ResidualPredictor,
    state: StreamState,
}

/// Where the stream is in its cycles.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) enum Clock {
    /// The phase tracked from vision.
    Vision(PhaseTracker),
    /// Frames since the cycle start, with the recent frames the boundary search needs.
    FrameCount {
        /// The cycle boundaries.
        tracker: CycleTracker,
        /// The last frames' estimates and residuals.
        recent: Recent,
    },
}

/// Everything a stream remembers between frames but its residual predictor.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct StreamState {
    clock: Clock,
    accumulator: Accumulator,
    /// The image channel's state, when the detector has one.
    image: Option<ImageStream>,
    /// The mask clean-up's state.
    cleaner: MaskCleaner,
    /// The camera checks' state (the registration in force), with a camera template.
    camera: Option<CameraStream>,
    /// The phase the next frame is expected at (the last frame's, one on), for the camera's
    /// foreground count by phase.
    expected_phase: usize,
    /// When the camera last vouched for a frame (or the stream's first frame's time).
    last_vouched: Option<f64>,
    /// Whether vision has been lost for longer than the model's limit.
    vision_lost: bool,
    /// Whether the last frame had a camera fault.
    camera_fault: bool,
    /// Frames with a vision estimate still needed before the phase is known again, after the
    /// phase tracker lost it.
    relock: usize,
    /// The last few tested frames: index, the accumulator before it and `last_vouched`
    /// before it, so that the evidence of frames just before a camera fault can be withdrawn.
    suspect: VecDeque<(u64, Accumulator, Option<f64>)>,
    next_index: u64,
    last_time: Option<f64>,
}

impl Detector {
    /// A new stream, starting at the first frame of a cycle; it owns a handle on this
    /// detector.
    pub fn stream(&self) -> DetectorStream {
        DetectorStream::new(self.clone())
    }
}

impl DetectorStream {
    /// A stream at the first frame of a cycle.
    pub(crate) fn new(detector: Detector) -> Self {
        let fitted = detector.fitted();
        let parts = &fitted.parts;
        let joints = detector.joints();
        let clock = match &parts.phase {
            PhaseSource::Vision { template, .. } => Clock::Vision(template.tracker()),
            PhaseSource::FrameCount(cycle) => {
                Clock::FrameCount { tracker: CycleTracker::new(), recent: Recent::new(cycle.memory(), joints) }
            }
        };
        let state = StreamState {
            clock,
            accumulator: parts.accumulation.start(joints),
            image: parts.image.as_ref().map(ImageStream::new),
            cleaner: parts.cleanup.cleaner(),
            camera: parts.camera.as_ref().map(|_| CameraStream::new()),
            expected_phase: 0,
            last_vouched: None,
            vision_lost: false,
            camera_fault: false,
            relock: 0,
            suspect: VecDeque::new(),
            next_index: 0,
            last_time: None,
        };
        let mut predictor = fitted.predictor.clone();
        predictor.restart();
        Self { detector, predictor, state }
    }

    /// A stream from saved parts (`crate::checkpoint`).
    pub(crate) fn from_saved(detector: Detector, predictor: ResidualPredictor, state: StreamState) -> Self {
        Self { detector, predictor, state }
    }

    /// The parts a checkpoint saves.
    pub(crate) fn saved(&self) -> (&ResidualPredictor, &StreamState) {
        (&self.predictor, &self.state)
    }

    /// The detector this stream runs on.
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Frames seen so far, lost frames included.
    pub fn frames(&self) -> u64 {
        self.state.next_index
    }

    /// The shift (columns, rows) the camera's image is registered at: masks are moved back by
    /// it before the estimator sees them.
    pub fn camera_shift(&self) -> (i32, i32) {
        self.state.camera.as_ref().map_or((0, 0), CameraStream::registered)
    }

    /// Tests one frame.
    pub fn push(&mut self, input: FrameInput<'_>) -> FrameReport {
        self.push_with(input, None, |estimator, mask, out| estimator.estimate_into(mask, out).is_ok())
    }

    /// Reports a frame that cannot be tested for a reason found before the stream: a live
    /// feed's mask without a controller reading close enough ([`Degradation::EncoderStale`]),
    /// or an unreadable image ([`Degradation::MaskUnreadable`], with an empty `mask` in its
    /// place). The mask still goes through the camera checks and the phase tracker, as any
    /// degraded frame's does, so the stream's state is the one it would have had; nothing is
    /// tested and no alarm is raised. An earlier reason the stream finds itself (a timestamp
    /// going back, a camera fault) is reported instead.
    pub fn push_degraded(&mut self, mask: &Mask, time_s: f64, reason: Degradation) -> FrameReport {
        let input = FrameInput { mask, reported: &[], time_s };
        self.push_with(input, Some(reason), |estimator, mask, out| estimator.estimate_into(mask, out).is_ok())
    }

    /// Tests one frame whose vision estimate (radians, `J` values) was
    /// computed by the caller with this detector's estimator, e.g. in a batch
    /// shared by several detectors, on the mask after the detector's
    /// clean-up ([`vistr_data::MaskCleanup::clean_run`] of the raw run). The raw mask is
    /// still checked, cleaned and given to the image channel. While the camera is
    /// re-registered ([`FrameReport::camera_shift`] not zero), `estimate` is of the unshifted
    /// mask and is not used: the detector's own estimator estimates the shifted one.
    /// With the `shared-estimates` feature.
    #[cfg(feature = "shared-estimates")]
    pub fn push_estimated(&mut self, input: FrameInput<'_>, estimate: &[f64]) -> FrameReport {
        self.push_with(input, None, |_, _, out| {
            let fits = estimate.len() == out.len();
            if fits {
                out.copy_from_slice(estimate);
            }
            fits
        })
    }

    fn push_with(
        &mut self,
        input: FrameInput<'_>,
        given: Option<Degradation>,
        estimate_into: impl FnOnce(&Estimator, &Mask, &mut [f64]) -> bool,
    ) -> FrameReport {
        // A handle, so that the state can change while the parts are read.
        let detector = self.detector.clone();
        let fitted = detector.fitted();
        let parts = &fitted.parts;
        let j = detector.joints();

        // Validate: the timestamp, the mask's size (once), the camera's view.
        let mut degraded = self.check_time(parts, input.time_s);
        // A reason from before the stream comes after the stream's own timing verdict.
        if let Some(reason) = given {
            degraded.get_or_insert(reason);
        }
        let expected = (parts.info.height, parts.info.width);
        let got = (input.mask.height(), input.mask.width());
        let fits = got == expected;
        // The camera's verdict comes from the mask alone; a bumped camera's mask is moved
        // back to where the fit saw the robot before anything else sees it.
        let s = &mut self.state;
        let check = match (&mut s.camera, &parts.camera) {
            (Some(camera), Some(template)) if fits => {
                let phase = (s.relock == 0).then_some(s.expected_phase);
                Some(camera.observe(template, input.mask, phase))
            }
            _ => None,
        };
        let (camera_verdict, camera_shift, corrected, plausible) =
            check.map_or((None, (0, 0), None, false), |c| (c.verdict, c.shift, c.corrected, c.plausible));
        if camera_verdict.is_some() && !s.camera_fault {
            // The frames just before a camera fault is seen may already have been affected
            // (an occluder comes into view gradually): their evidence is withdrawn and they
            // count as blind.
            if let Some((_, accumulator, vouched)) = s.suspect.pop_front() {
                s.accumulator = accumulator;
                s.last_vouched = vouched;
            }
            s.suspect.clear();
        }
        s.camera_fault = camera_verdict.is_some();

        // Estimate, on the registered and cleaned mask.
        let registered = corrected.as_ref().unwrap_or(input.mask);
        let cleaned;
        let mask = if parts.cleanup.is_none() || !fits {
            registered
        } else {
            cleaned = s.cleaner.push(registered);
            &cleaned
        };
        // The camera's count by phase is tighter than the plausible range, on the same mask
        // unless a clean-up changed it.
        let checked = plausible && parts.cleanup.is_none();
        let usable = match camera_verdict {
            Some(verdict) => Err(verdict),
            None if !fits => Err(Degradation::MaskSize { got, expected }),
            None if checked => Ok(()),
            None => plausible_count(mask, parts.plausible_pixels),
        };
        let estimate = match usable {
            Ok(()) => {
                let mut e = vec![0.0; j];
                let estimated = if camera_shift == (0, 0) {
                    estimate_into(&parts.estimator, mask, &mut e)
                } else {
                    parts.estimator.estimate_into(mask, &mut e).is_ok()
                };
                estimated.then_some(e)
            }
            Err(reason) => {
                degraded.get_or_insert(named_for(reason, parts));
                None
            }
        };
        if estimate.is_some() {
            self.state.relock = self.state.relock.saturating_sub(1);
        }
        let before_vouched = self.state.last_vouched;
        let vision_lost = self.watch_vision(parts, !degraded.as_ref().is_some_and(Degradation::is_camera));
        if input.reported.len() != j {
            degraded.get_or_insert(Degradation::AngleCount { got: input.reported.len(), expected: j });
        } else if let Some(joint) = input.reported.iter().position(|a| !a.is_finite()) {
            degraded.get_or_insert(Degradation::NonFiniteAngle { joint });
        }
        let residual = match (&estimate, &degraded) {
            (Some(e), None) => Some(input.reported.iter().zip(e).map(|(a, b)| a - b).collect::<Vec<f64>>()),
            _ => None,
        };

        // The frame's phase: from vision, or frames since the cycle start.
        let s = &mut self.state;
        let index = s.next_index;
        let (cycle, phase) = match (&mut s.clock, &parts.phase) {
            (Clock::Vision(tracker), PhaseSource::Vision { template, .. }) => {
                let (cycle, phase) = tracker.observe(template, estimate.as_deref());
                (cycle, phase as u64)
            }
            (Clock::FrameCount { tracker, .. }, _) => (tracker.cycle, tracker.phase(index)),
            (Clock::Vision(_), PhaseSource::FrameCount(_)) => unreachable!("a stream's clock is its model's"),
        };
        let mut report = FrameReport {
            frame: index,
            cycle,
            phase,
            estimate: None,
            residual: None,
            predictive_mean: None,
            omega: None,
            predictive_sd: None,
            statistic: None,
            threshold: parts.threshold.value,
            alarm: false,
            image_statistic: None,
            image_threshold: parts.image.as_ref().map(|c| c.threshold().value),
            contributions: None,
            degraded: None,
            camera_shift,
            vision_lost,
        };

        // Score the residual against the one-step predictive at the frame's phase.
        let mut scored = false;
        if let Some(r) = &residual {
            let predicted = match self.predictor.predict(phase as usize) {
                Ok(prediction) => self.predictor.observe(Some(r)).is_ok().then_some(prediction),
                Err(_) => {
                    degraded = Some(Degradation::PastHorizon);
                    None
                }
            };
            if let Some(mut predicted) = predicted {
                if let (Some(camera), Some(e), true) = (&parts.camera, &estimate, camera_shift != (0, 0)) {
                    // The registration is good to a fraction of a pixel only.
                    let extra = registration_spread(&parts.estimator, mask, e, camera_shift, camera);
                    for (sd, x) in predicted.sd.iter_mut().zip(extra) {
                        *sd = sd.hypot(x);
                    }
                }
                let u = standardized(r, &predicted.mean, &predicted.sd);

                // Accumulate, remembering the state before this frame while it may still
                // be withdrawn.
                let s = &mut self.state;
                let guard = parts.camera.as_ref().map_or(0, |c| c.settings.guard_frames as u64);
                if guard > 0 {
                    while s.suspect.front().is_some_and(|&(f, _, _)| f + guard <= index) {
                        s.suspect.pop_front();
                    }
                    s.suspect.push_back((index, s.accumulator.clone(), before_vouched));
                }
                let mut contributions = vec![0.0; j];
                let statistic = s.accumulator.update(&u, &fitted.correlation_inverse, &mut contributions);
                report.statistic = Some(statistic);
                report.alarm = parts.threshold.alarm(statistic);
                report.predictive_mean = Some(predicted.mean);
                report.omega = Some(predicted.omega);
                report.predictive_sd = Some(predicted.sd);
                report.contributions = Some(contributions);
                scored = true;

                // Fuse with the image channel.
                if let (Some(stream), Some(runtime), Some(channel), Clock::Vision(_)) =
                    (&mut s.image, &fitted.image, &parts.image, &s.clock)
                {
                    report.image_statistic = stream.observe(channel, runtime, mask, phase as usize);
                    report.alarm |= report.image_statistic.is_some_and(|g| channel.threshold().alarm(g));
                }
            }
        }
        if !scored {
            // Nothing to condition on: later frames see a gap here.
            let _ = self.predictor.observe(None);
        }
        report.degraded = if scored { None } else { degraded.or(Some(Degradation::PastHorizon)) };
        self.finish_frame(parts, estimate.as_deref(), if scored { residual.as_deref() } else { None });
        self.state.expected_phase = report.phase as usize + 1;
        report.estimate = estimate;
        report.residual = residual;
        report
    }

    /// Whether vision has been lost for longer than the model's limit, given whether the
    /// camera vouches for this frame (`check_time` has set its time). When vision returns
    /// after such a stretch, the phase tracker re-acquires the phase from scratch: it ran
    /// blind, one frame a frame, and the arm's holds do not keep to that pace.
    fn watch_vision(&mut self, parts: &DetectorParts, vouched: bool) -> bool {
        let Some(limit) = parts.camera.as_ref().map(|c| c.settings.vision_lost_s) else {
            return false;
        };
        let s = &mut self.state;
        let Some(now) = s.last_time else { return false };
        let since = *s.last_vouched.get_or_insert(now);
        if vouched {
            if s.vision_lost
                && let Clock::Vision(tracker) = &mut s.clock
            {
                tracker.lose();
                s.relock = PHASE_RELOCK_FRAMES;
            }
            s.last_vouched = Some(now);
            s.vision_lost = false;
        } else if now - since > limit {
            s.vision_lost = true;
        }
        s.vision_lost
    }

    /// Validates the timestamp; steps over lost frames.
    fn check_time(&mut self, parts: &DetectorParts, time_s: f64) -> Option<Degradation> {
        let s = &mut self.state;
        let previous = s.last_time;
        let Some(previous) = previous else {
            if time_s.is_finite() {
                s.last_time = Some(time_s);
                return None;
            }
            return Some(Degradation::BadTimestamp { previous: f64::NAN, time_s });
        };
        let dt = time_s - previous;
        if !(time_s.is_finite() && dt > 0.0) {
            // The frame still took its slot in time: assume the nominal spacing.
            s.last_time = Some(previous + 1.0 / parts.info.fps);
            return Some(Degradation::BadTimestamp { previous, time_s });
        }
        s.last_time = Some(time_s);
        let steps = (dt * parts.info.fps).round();
        if steps < 2.0 {
            return None;
        }
        let missing = (steps - 1.0).min(u64::MAX as f64) as u64;
        // The lost frames advance the phase the next frame is expected at.
        s.expected_phase = s.expected_phase.saturating_add(missing.min(usize::MAX as u64) as usize);
        let cycle = parts.phase.nominal_length() as u64;
        if missing > MAX_GAP_CYCLES * cycle {
            // The phase is lost: resume as if a cycle started here.
            s.next_index = s.next_index.saturating_add(missing);
            match &mut s.clock {
                Clock::FrameCount { tracker, .. } => {
                    *tracker = CycleTracker::starting_at(s.next_index, tracker.cycle + 1);
                }
                Clock::Vision(tracker) => {
                    tracker.lose();
                    s.relock = PHASE_RELOCK_FRAMES;
                }
            }
            self.predictor.restart();
            // Evidence from before so long a gap says nothing about now.
            s.accumulator.reset();
            if let Some(image) = &mut s.image {
                image.reset();
            }
            s.cleaner.reset();
        } else {
            for _ in 0..missing {
                let _ = self.predictor.observe(None);
                if let (Clock::Vision(tracker), PhaseSource::Vision { template, .. }) =
                    (&mut self.state.clock, &parts.phase)
                {
                    tracker.observe(template, None);
                }
                self.finish_frame(parts, None, None);
            }
        }
        Some(Degradation::TimestampGap { missing })
    }

    /// Remembers the frame, then lets the cycle tracker move the boundary.
    fn finish_frame(&mut self, parts: &DetectorParts, estimate: Option<&[f64]>, residual: Option<&[f64]>) {
        let s = &mut self.state;
        let index = s.next_index;
        s.next_index += 1;
        // The phase and the cycles come from the vision tracker, or from here.
        let (Clock::FrameCount { tracker, recent }, PhaseSource::FrameCount(model)) = (&mut s.clock, &parts.phase)
        else {
            return;
        };
        recent.push(index, estimate, residual);
        let boundary = tracker.observe(model, index, || model.cost(recent.last_estimates(model.template_length())));
        if boundary.restart {
            self.predictor.restart();
            for k in 0..recent.len() {
                let frame = recent.get(k);
                if frame.index >= tracker.start {
                    let _ = self.predictor.observe(frame.residual);
                }
            }
        }
    }
}

/// An empty mask of a cell whose masks carry object ids means none of the robot's ids is in
/// the image: it has its own reason.
fn named_for(reason: Degradation, parts: &DetectorParts) -> Degradation {
    match (reason, &parts.info.object_ids) {
        (Degradation::EmptyMask, Some(ids)) => Degradation::ObjectsAbsent { ids: ids.clone() },
        (reason, _) => reason,
    }
}

/// Whether the mask's foreground count is plausible for the cell.
fn plausible_count(mask: &Mask, range: (u64, u64)) -> Result<(), Degradation> {
    let pixels = mask.count_ones() as u64;
    if pixels == 0 {
        Err(Degradation::EmptyMask)
    } else if pixels < range.0 || pixels > range.1 {
        Err(Degradation::ImplausibleMask { pixels, range })
    } else {
        Ok(())
    }
}
