//! Detection metrics per run, and aggregated per attack type and severity.
//!
//! - **False-alarm rate**: the share of clean tested frames (every frame of a
//!   nominal run, the frames before the onset of an attack run) that alarm.
//! - **Alarm frequency after onset**: the share of tested frames from the
//!   onset on that alarm.
//! - **Alarm frequency where the data are false**: the same over the attacked
//!   frames whose reported angles differ from the executed ones (`truth.csv`)
//!   by more than nominal encoder error; a detector is only better than
//!   chance if this clearly exceeds its false-alarm rate.
//! - **Detection delay**: frames from the onset to the first alarm at or
//!   after it; a run without one is undetected and its delay is censored at
//!   its number of attacked frames.
//! - **Detected in deviation**: a run whose first alarm after the onset falls
//!   on a frame whose data are false. Any alarm after the onset is not
//!   enough: over hundreds of frames, a nominal run of the same length alarms
//!   by chance.
//! - **Delay from the deviation**: frames from the first false-data frame to
//!   the first alarm on a false-data frame, censored at the run's number of
//!   false-data frames.
//! - **ARL0**: the in-control average run length, clean frames per false
//!   alarm.
//!
//! Degraded frames are not tested, so they count in none of the rates.
//!
//! Camera faults (a run's manifest `fault`), per run ([`FaultTally`]):
//!
//! - **attack alarms on fault frames** (tested frames inside the fault) and on the run's
//!   other frames: a camera fault should not raise attack alarms, so both should be at most
//!   the false-alarm rate;
//! - **faults flagged**: the share of fault frames degraded with a camera reason
//!   ([`vistr_detect::Degradation::is_camera`]), and the delay in frames from the fault's onset to
//!   the first such frame. For dropped frames the fault frames are the first recorded frame
//!   after each gap (the only frames that can show it).
//!
//! [`CameraTally`] is the run's camera status as `vistr detect` prints it.

use serde::{Deserialize, Serialize};

use vistr_detect::FrameReport;

/// The largest `|truth − reported|` (degrees, any joint) over the clean
/// frames of `runs` that have a `truth.csv` (nominal runs, attack runs before
/// the onset): attacked frames beyond it carry false data. `None` without truth.
pub fn false_data_limit_deg(runs: &[&vistr_data::Run]) -> Option<f64> {
    let mut largest: Option<f64> = None;
    for run in runs {
        let Some(truth) = run.truth() else { continue };
        let clean = run.info().attack().map_or(run.len(), |a| a.onset_frame.min(run.len()));
        for k in 0..clean {
            let d = false_data_deg(run, truth, k);
            largest = Some(largest.map_or(d, |l: f64| l.max(d)));
        }
    }
    largest
}

/// `max_j |reported_j − truth_j|` of frame `k`, degrees.
pub fn false_data_deg(run: &vistr_data::Run, truth: &vistr_data::Angles, k: usize) -> f64 {
    run.reported().frame(k).iter().zip(truth.frame(k)).map(|(a, b)| (a - b).abs().to_degrees()).fold(0.0, f64::max)
}

/// Whether frame `k` of `run` is an attacked frame with false data, given
/// [`false_data_limit_deg`].
pub fn is_false_data(run: &vistr_data::Run, k: usize, limit_deg: Option<f64>) -> bool {
    match (limit_deg, run.truth(), run.info().attack()) {
        (Some(limit), Some(truth), Some(attack)) if k >= attack.onset_frame => false_data_deg(run, truth, k) > limit,
        _ => false,
    }
}

/// A deviation whose size flickers around the false-data limit is one
/// segment: a frame within this many frames after a false-data frame is
/// inside the deviating segment (1 s at 30 fps).
pub const DEVIATION_GAP_FRAMES: u64 = 30;

/// One run's tally.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunTally {
    /// The run.
    pub run: String,
    /// The attack's onset frame, for attack runs.
    pub onset: Option<u64>,
    /// Frames seen.
    pub frames: u64,
    /// Frames not tested.
    pub degraded: u64,
    /// Tested frames before the onset (all, for nominal runs), and their alarms.
    pub clean: (u64, u64),
    /// Tested frames from the onset on, and their alarms.
    pub attacked: (u64, u64),
    /// Tested attacked frames whose data are false, and their alarms.
    pub deviating: (u64, u64),
    /// The first alarm anywhere.
    pub first_alarm: Option<u64>,
    /// The first alarm at or after the onset.
    pub first_alarm_after_onset: Option<u64>,
    /// Whether that first alarm fell inside a deviating segment (on a
    /// false-data frame or at most [`DEVIATION_GAP_FRAMES`] after one).
    #[serde(default)]
    pub first_alarm_after_onset_deviating: bool,
    /// The last false-data frame seen.
    #[serde(default)]
    pub last_deviating: Option<u64>,
    /// The first tested frame whose data are false.
    #[serde(default)]
    pub first_deviating: Option<u64>,
    /// The first alarm inside a deviating segment.
    #[serde(default)]
    pub first_alarm_in_deviation: Option<u64>,
    /// What the camera went through.
    #[serde(default)]
    pub camera: CameraTally,
    /// The run's camera fault, when its manifest records one ([`RunTally::of_run`]).
    #[serde(default)]
    pub fault: Option<FaultTally>,
}

impl RunTally {
    /// An empty tally; `onset` for attack runs.
    pub fn new(run: impl Into<String>, onset: Option<u64>) -> Self {
        Self {
            run: run.into(),
            onset,
            frames: 0,
            degraded: 0,
            clean: (0, 0),
            attacked: (0, 0),
            deviating: (0, 0),
            first_alarm: None,
            first_alarm_after_onset: None,
            first_alarm_after_onset_deviating: false,
            last_deviating: None,
            first_deviating: None,
            first_alarm_in_deviation: None,
            camera: CameraTally::default(),
            fault: None,
        }
    }

    /// An empty tally of a dataset run: its attack's onset and its camera fault, if any.
    pub fn of_run(run: &vistr_data::Run) -> Self {
        let onset = run.info().attack().map(|a| a.onset_frame as u64);
        Self { fault: run.info().fault().map(FaultTally::new), ..Self::new(run.id(), onset) }
    }

    /// Adds the report of the run's frame `frame`; `deviating` if its data
    /// are known to be false.
    pub fn add(&mut self, frame: u64, report: &FrameReport, deviating: bool) {
        self.frames += 1;
        self.camera.add(frame, report);
        if let Some(fault) = &mut self.fault {
            fault.add(frame, report);
        }
        if report.degraded.is_some() {
            self.degraded += 1;
            return;
        }
        let alarm = u64::from(report.alarm);
        if deviating {
            self.last_deviating = Some(frame);
        }
        let in_segment = self.last_deviating.is_some_and(|last| frame - last <= DEVIATION_GAP_FRAMES);
        if report.alarm && self.first_alarm.is_none() {
            self.first_alarm = Some(frame);
        }
        match self.onset {
            Some(onset) if frame >= onset => {
                self.attacked.0 += 1;
                self.attacked.1 += alarm;
                if deviating {
                    self.deviating.0 += 1;
                    self.deviating.1 += alarm;
                    self.first_deviating.get_or_insert(frame);
                }
                if report.alarm && in_segment {
                    self.first_alarm_in_deviation.get_or_insert(frame);
                }
                if report.alarm && self.first_alarm_after_onset.is_none() {
                    self.first_alarm_after_onset = Some(frame);
                    self.first_alarm_after_onset_deviating = in_segment;
                }
            }
            _ => {
                self.clean.0 += 1;
                self.clean.1 += alarm;
            }
        }
    }

    /// Whether the first alarm after the onset came before the first
    /// false-data frame (or the run had none).
    pub fn alarmed_before_deviation(&self) -> bool {
        match (self.first_alarm_after_onset, self.first_deviating) {
            (Some(alarm), Some(deviating)) => alarm < deviating,
            (Some(_), None) => true,
            (None, _) => false,
        }
    }

    /// Frames from the onset to the first alarm after it, or `None` if undetected.
    pub fn delay(&self) -> Option<u64> {
        Some(self.first_alarm_after_onset? - self.onset?)
    }

    /// The delay, censored at the number of attacked frames when undetected.
    pub fn censored_delay(&self) -> Option<u64> {
        let onset = self.onset?;
        Some(self.delay().unwrap_or(self.frames.saturating_sub(onset)))
    }

    /// Whether the first alarm after the onset fell inside a deviating segment.
    pub fn detected_in_deviation(&self) -> bool {
        self.first_alarm_after_onset_deviating
    }

    /// Frames from the first false-data frame to the first alarm inside a
    /// deviating segment, censored at the number of false-data frames; `None`
    /// if the run has none.
    pub fn censored_deviation_delay(&self) -> Option<u64> {
        let start = self.first_deviating?;
        Some(self.first_alarm_in_deviation.map_or(self.deviating.0, |alarm| alarm - start))
    }
}

/// A run's camera status, from its reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraTally {
    /// Frames whose mask was empty or not the robot (`empty_mask`, `objects_absent`, `tracker_lost`).
    pub tracker_lost: u64,
    /// Frames with part of the robot hidden (`occluded`, the frames just after included).
    pub occluded: u64,
    /// Frames seen while a camera move was being established (`camera_moved` with a shift).
    pub moving: u64,
    /// Frames of a move no shift explains (`camera_moved` without one: refit).
    pub unexplained: u64,
    /// Frames with an implausible foreground count or a mask of the wrong size.
    pub implausible: u64,
    /// Frames missing from the stream (timestamp gaps) and the gaps.
    pub dropped: (u64, u64),
    /// Frames with `vision_lost`, and the stretches of them.
    pub vision_lost: (u64, u64),
    /// Each re-registration: the first frame tested at the new shift, and the shift.
    pub registrations: Vec<(u64, (i32, i32))>,
    /// The last frame's `vision_lost` and shift (to count stretches and changes).
    last: (bool, (i32, i32)),
}

impl CameraTally {
    /// Adds the report of frame `frame`.
    pub fn add(&mut self, frame: u64, report: &FrameReport) {
        use vistr_detect::Degradation as D;
        match &report.degraded {
            Some(D::EmptyMask | D::ObjectsAbsent { .. } | D::TrackerLost { .. }) => self.tracker_lost += 1,
            Some(D::Occluded { .. }) => self.occluded += 1,
            Some(D::CameraMoved { seen: Some(_), .. }) => self.moving += 1,
            Some(D::CameraMoved { seen: None, .. }) => self.unexplained += 1,
            Some(D::ImplausibleMask { .. } | D::MaskSize { .. }) => self.implausible += 1,
            Some(D::TimestampGap { missing }) => self.dropped = (self.dropped.0 + missing, self.dropped.1 + 1),
            _ => {}
        }
        if report.vision_lost {
            self.vision_lost.0 += 1;
            self.vision_lost.1 += u64::from(!self.last.0);
        }
        if report.camera_shift != self.last.1 {
            self.registrations.push((frame, report.camera_shift));
        }
        self.last = (report.vision_lost, report.camera_shift);
    }

    /// Whether the camera had nothing to report.
    pub fn is_ok(&self) -> bool {
        *self == Self { last: self.last, ..Self::default() }
    }

    /// The status in words: `ok`, or what happened, `; `-separated.
    pub fn status(&self) -> String {
        let mut parts: Vec<String> = self
            .registrations
            .iter()
            .map(|(frame, (dx, dy))| match (dx, dy) {
                (0, 0) => format!("camera back in place at frame {frame}"),
                _ => format!("camera moved by ({dx}, {dy}) px: re-registered at frame {frame}"),
            })
            .collect();
        let frames = |n: u64, what: &str, parts: &mut Vec<String>| {
            if n > 0 {
                parts.push(format!("{what} {n} frame{}", if n == 1 { "" } else { "s" }));
            }
        };
        frames(self.moving, "camera moving", &mut parts);
        if self.unexplained > 0 {
            parts.push(format!("camera moved: refit ({} frames)", self.unexplained));
        }
        frames(self.occluded, "occluded", &mut parts);
        frames(self.tracker_lost, "tracker lost", &mut parts);
        frames(self.implausible, "implausible mask", &mut parts);
        if self.dropped.1 > 0 {
            parts.push(format!("{} frames dropped in {} gaps", self.dropped.0, self.dropped.1));
        }
        if self.vision_lost.1 > 0 {
            let (frames, times) = self.vision_lost;
            parts.push(format!("vision lost {times} time{} ({frames} frames)", if times == 1 { "" } else { "s" }));
        }
        if parts.is_empty() { "ok".into() } else { parts.join("; ") }
    }
}

/// A run's camera fault (its manifest's `fault`) against the detector's reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultTally {
    /// The fault's `type`.
    pub kind: String,
    /// Its first frame.
    pub onset: u64,
    /// One past its last frame.
    pub end: u64,
    /// For dropped frames, the first recorded frame after each gap (the fault frames).
    pub after_gaps: Vec<u64>,
    /// Fault frames seen, and those degraded with a camera reason.
    pub flagged: (u64, u64),
    /// Tested fault frames, and their (attack) alarms.
    pub on_fault: (u64, u64),
    /// Tested frames outside the fault, and their alarms.
    pub elsewhere: (u64, u64),
    /// The first frame at or after the onset degraded with a camera reason.
    pub first_flag: Option<u64>,
}

impl FaultTally {
    /// An empty tally of `fault`.
    pub fn new(fault: &vistr_data::Fault) -> Self {
        let after_gaps = match &fault.kind {
            vistr_data::FaultKind::DroppedFrames { gaps } => gaps.iter().map(|g| g.after_frame as u64 + 1).collect(),
            _ => Vec::new(),
        };
        Self {
            kind: fault.kind.as_str().to_string(),
            onset: fault.onset_frame as u64,
            end: fault.end_frame as u64,
            after_gaps,
            flagged: (0, 0),
            on_fault: (0, 0),
            elsewhere: (0, 0),
            first_flag: None,
        }
    }

    /// Whether frame `frame` is one of the fault's frames.
    pub fn is_fault_frame(&self, frame: u64) -> bool {
        if self.after_gaps.is_empty() {
            (self.onset..self.end).contains(&frame)
        } else {
            self.after_gaps.contains(&frame)
        }
    }

    /// Adds the report of frame `frame`.
    pub fn add(&mut self, frame: u64, report: &FrameReport) {
        let camera = report.degraded.as_ref().is_some_and(vistr_detect::Degradation::is_camera);
        if camera && frame >= self.onset {
            self.first_flag.get_or_insert(frame);
        }
        let fault = self.is_fault_frame(frame);
        if fault {
            self.flagged = (self.flagged.0 + 1, self.flagged.1 + u64::from(camera));
        }
        if report.degraded.is_none() {
            let tested = if fault { &mut self.on_fault } else { &mut self.elsewhere };
            *tested = (tested.0 + 1, tested.1 + u64::from(report.alarm));
        }
    }

    /// The share of fault frames flagged with a camera reason, `None` without fault frames.
    pub fn flagged_share(&self) -> Option<f64> {
        rate((self.flagged.0, self.flagged.1))
    }

    /// Frames from the onset to the first frame flagged with a camera reason, `None` if none was.
    pub fn flag_delay(&self) -> Option<u64> {
        Some(self.first_flag? - self.onset)
    }
}

/// The in-control average run length of `runs`: clean tested frames per
/// false alarm, `None` without clean frames or without false alarms.
pub fn arl0_frames<'a>(runs: impl IntoIterator<Item = &'a RunTally>) -> Option<f64> {
    let (frames, alarms) = runs.into_iter().fold((0, 0), |acc, r| (acc.0 + r.clean.0, acc.1 + r.clean.1));
    (frames > 0 && alarms > 0).then(|| frames as f64 / alarms as f64)
}

/// Alarms over tested frames, `None` when there were none.
pub fn rate((frames, alarms): (u64, u64)) -> Option<f64> {
    (frames > 0).then(|| alarms as f64 / frames as f64)
}

/// An attack group's summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttackSummary {
    /// `replay`, `injection`, ...
    pub kind: String,
    /// The manifest's `profile` (`constant`, `ramp`, `step`), empty if none.
    pub profile: String,
    /// The manifest's severity, if any.
    pub severity_cm: Option<f64>,
    /// Runs in the group.
    pub runs: usize,
    /// Runs with an alarm at or after the onset.
    pub detected_runs: usize,
    /// Runs whose first alarm after the onset fell on a false-data frame.
    #[serde(default)]
    pub detected_in_deviation_runs: usize,
    /// Runs whose first alarm after the onset came before their first
    /// false-data frame: the attack was acting, its deviation still below
    /// the false-data limit (an early detection, or chance: compare with the
    /// false-alarm rate over the frames from the onset to that alarm).
    #[serde(default)]
    pub alarmed_before_deviation_runs: usize,
    /// Runs with an alarm inside a deviating segment, whenever their first
    /// alarm after the onset came (the detection floor's count: a run that
    /// alarmed early and went on alarming through the deviation saw it).
    #[serde(default)]
    pub alarmed_in_deviation_runs: usize,
    /// Mean over runs of the alarm frequency after onset.
    pub alarm_frequency: Option<f64>,
    /// Mean over runs of the alarm frequency on frames whose data are false.
    pub deviating_alarm_frequency: Option<f64>,
    /// Mean over runs of the censored detection delay, frames.
    pub detection_delay_frames: Option<f64>,
    /// Mean over runs of the censored delay from the first false-data frame, frames.
    #[serde(default)]
    pub deviation_delay_frames: Option<f64>,
    /// Tested frames whose data are false, summed over runs.
    pub deviating_frames: u64,
}

impl AttackSummary {
    /// Summarises the tallies of one group's runs.
    pub fn from_runs(
        kind: impl Into<String>,
        profile: impl Into<String>,
        severity_cm: Option<f64>,
        runs: &[&RunTally],
    ) -> Self {
        let mean = |values: Vec<f64>| (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64);
        Self {
            kind: kind.into(),
            profile: profile.into(),
            severity_cm,
            runs: runs.len(),
            detected_runs: runs.iter().filter(|r| r.delay().is_some()).count(),
            detected_in_deviation_runs: runs.iter().filter(|r| r.detected_in_deviation()).count(),
            alarmed_before_deviation_runs: runs.iter().filter(|r| r.alarmed_before_deviation()).count(),
            alarmed_in_deviation_runs: runs.iter().filter(|r| r.first_alarm_in_deviation.is_some()).count(),
            alarm_frequency: mean(runs.iter().filter_map(|r| rate(r.attacked)).collect()),
            deviating_alarm_frequency: mean(runs.iter().filter_map(|r| rate(r.deviating)).collect()),
            detection_delay_frames: mean(runs.iter().filter_map(|r| r.censored_delay()).map(|d| d as f64).collect()),
            deviation_delay_frames: mean(
                runs.iter().filter_map(|r| r.censored_deviation_delay()).map(|d| d as f64).collect(),
            ),
            deviating_frames: runs.iter().map(|r| r.deviating.0).sum(),
        }
    }
}

/// An attack run's group: type, the manifest's `profile` (empty if none),
/// and the severity's bits (severities are non-negative, so their bits sort
/// like their values).
pub type AttackGroup = (String, String, Option<u64>);

/// The group of an attack run, `None` for a nominal run.
pub fn attack_group(run: &vistr_data::Run) -> Option<AttackGroup> {
    let a = run.info().attack()?;
    let profile = a.extra.get("profile").and_then(|v| v.as_str()).unwrap_or("").to_string();
    Some((a.kind.as_str().to_string(), profile, a.severity_cm.map(f64::to_bits)))
}

/// The attack runs among `runs` (with their tallies), grouped by type,
/// profile and severity, in that order.
pub fn attack_summaries(runs: &[&vistr_data::Run], tallies: &[&RunTally]) -> Vec<AttackSummary> {
    let mut groups: std::collections::BTreeMap<AttackGroup, (Option<f64>, Vec<&RunTally>)> = Default::default();
    for (run, tally) in runs.iter().zip(tallies) {
        if let Some(key) = attack_group(run) {
            let severity = run.info().attack().and_then(|a| a.severity_cm);
            groups.entry(key).or_insert((severity, Vec::new())).1.push(tally);
        }
    }
    groups
        .into_iter()
        .map(|((kind, profile, _), (severity, group))| AttackSummary::from_runs(kind, profile, severity, &group))
        .collect()
}

/// The false-alarm rate over the clean frames of `runs`.
pub fn false_alarm_rate<'a>(runs: impl IntoIterator<Item = &'a RunTally>) -> Option<f64> {
    rate(runs.into_iter().fold((0, 0), |acc, r| (acc.0 + r.clean.0, acc.1 + r.clean.1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(alarm: bool, degraded: bool) -> FrameReport {
        FrameReport {
            frame: 0,
            cycle: 0,
            phase: 0,
            estimate: None,
            residual: None,
            predictive_mean: None,
            omega: None,
            predictive_sd: None,
            statistic: Some(0.0),
            threshold: 1.0,
            alarm,
            image_statistic: None,
            image_threshold: None,
            contributions: None,
            degraded: degraded.then_some(vistr_detect::Degradation::EmptyMask),
            camera_shift: (0, 0),
            vision_lost: false,
        }
    }

    #[test]
    fn tallies_split_at_the_onset_and_censor_undetected_runs() {
        let mut hit = RunTally::new("a", Some(5));
        let mut miss = RunTally::new("b", Some(5));
        for k in 0..10u64 {
            hit.add(k, &report(k == 2 || k == 7 || k == 8, k == 9), k >= 6);
            miss.add(k, &report(false, false), false);
        }
        assert_eq!(hit.clean, (5, 1));
        assert_eq!(hit.attacked, (4, 2));
        assert_eq!(hit.deviating, (3, 2));
        assert_eq!((hit.first_alarm, hit.delay()), (Some(2), Some(2)));
        assert_eq!((miss.delay(), miss.censored_delay()), (None, Some(5)));
        let s = AttackSummary::from_runs("replay", "constant", Some(1.0), &[&hit, &miss]);
        assert_eq!((s.runs, s.detected_runs), (2, 1));
        assert!((s.detection_delay_frames.unwrap() - 3.5).abs() < 1e-12);
        assert!((s.alarm_frequency.unwrap() - 0.25).abs() < 1e-12);
        assert!((false_alarm_rate([&hit, &miss]).unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(arl0_frames([&hit, &miss]), Some(10.0));
        assert_eq!(arl0_frames([&miss]), None);
    }

    #[test]
    fn a_run_counts_as_detected_in_deviation_only_if_its_first_alarm_is_on_false_data() {
        // Onset at 5, false data from 8 on. `chance` alarms at 6, before the
        // deviation, then again at 9; `real` first alarms at 9.
        let mut chance = RunTally::new("chance", Some(5));
        let mut real = RunTally::new("real", Some(5));
        let mut silent = RunTally::new("silent", Some(5));
        for k in 0..14u64 {
            let deviating = k >= 8;
            chance.add(k, &report(k == 6 || k == 9, false), deviating);
            real.add(k, &report(k == 9, false), deviating);
            silent.add(k, &report(false, false), deviating);
        }
        assert!(!chance.detected_in_deviation() && real.detected_in_deviation());
        assert_eq!(chance.delay(), Some(1));
        assert_eq!((chance.censored_deviation_delay(), real.censored_deviation_delay()), (Some(1), Some(1)));
        assert_eq!(silent.censored_deviation_delay(), Some(6), "censored at the 6 false-data frames");
        let s = AttackSummary::from_runs("replay", "constant", Some(1.0), &[&chance, &real, &silent]);
        assert_eq!((s.detected_runs, s.detected_in_deviation_runs), (2, 1));
        assert!((s.deviation_delay_frames.unwrap() - 8.0 / 3.0).abs() < 1e-12);
        // A run without false data has no deviation delay.
        assert_eq!(RunTally::new("clean", Some(5)).censored_deviation_delay(), None);
    }

    #[test]
    fn a_deviating_segment_spans_short_dips_below_the_limit_and_no_more() {
        // Onset at 0; false data on frames 10..=12, then the deviation dips
        // below the limit. An alarm 20 frames after the last false-data frame
        // is inside the segment; one 31 frames after it is not.
        let deviating = |k: u64| (10..=12).contains(&k);
        let mut inside = RunTally::new("inside", Some(0));
        let mut outside = RunTally::new("outside", Some(0));
        for k in 0..60u64 {
            inside.add(k, &report(k == 32, false), deviating(k));
            outside.add(k, &report(k == 12 + DEVIATION_GAP_FRAMES + 1, false), deviating(k));
        }
        assert!(inside.detected_in_deviation());
        assert_eq!(inside.censored_deviation_delay(), Some(22));
        assert!(!outside.detected_in_deviation());
        assert_eq!(outside.censored_deviation_delay(), Some(3), "censored at the 3 false-data frames");
    }

    fn fault(kind: vistr_data::FaultKind, onset: usize, end: usize) -> vistr_data::Fault {
        vistr_data::Fault { kind, onset_frame: onset, end_frame: end, extra: Default::default() }
    }

    fn with(degraded: Option<vistr_detect::Degradation>, alarm: bool) -> FrameReport {
        FrameReport { degraded, ..report(alarm, false) }
    }

    #[test]
    fn a_fault_tally_counts_flags_from_the_onset_and_alarms_inside_and_outside_the_fault() {
        use vistr_detect::Degradation as D;
        // Fault on frames 10..20: frames 10 and 11 are still tested (one alarms), 12..20 are
        // occluded; frame 25 alarms outside the fault; frame 3 is a controller-side
        // degradation, which is not a camera flag.
        let mut t = FaultTally::new(&fault(vistr_data::FaultKind::Occlusion, 10, 20));
        for k in 0..30u64 {
            let occluded = D::Occluded { static_present: 0.5, pixels: 10, range: None, trailing: false };
            let r = match k {
                3 => with(Some(D::NonFiniteAngle { joint: 0 }), false),
                11 | 25 => with(None, true),
                12..20 => with(Some(occluded), false),
                _ => with(None, false),
            };
            t.add(k, &r);
        }
        assert_eq!(t.flagged, (10, 8));
        assert!((t.flagged_share().unwrap() - 0.8).abs() < 1e-12);
        assert_eq!((t.first_flag, t.flag_delay()), (Some(12), Some(2)));
        assert_eq!(t.on_fault, (2, 1));
        assert_eq!(t.elsewhere, (19, 1), "20 frames outside the fault, frame 3 not tested");
        assert!(FaultTally::new(&fault(vistr_data::FaultKind::Bump, 5, 9)).flag_delay().is_none());
    }

    #[test]
    fn dropped_frames_are_flagged_on_the_frame_after_each_gap() {
        use vistr_detect::Degradation as D;
        let gaps = vec![
            vistr_data::FrameGap { after_frame: 4, missing: 2 },
            vistr_data::FrameGap { after_frame: 9, missing: 1 },
        ];
        let mut t = FaultTally::new(&fault(vistr_data::FaultKind::DroppedFrames { gaps }, 5, 11));
        let mut camera = CameraTally::default();
        for k in 0..15u64 {
            let r = match k {
                5 => with(Some(D::TimestampGap { missing: 2 }), false),
                10 => with(Some(D::TimestampGap { missing: 1 }), false),
                _ => with(None, k == 7),
            };
            t.add(k, &r);
            camera.add(k, &r);
        }
        assert!(t.is_fault_frame(5) && t.is_fault_frame(10) && !t.is_fault_frame(7));
        assert_eq!((t.flagged, t.flag_delay()), ((2, 2), Some(0)));
        assert_eq!((t.on_fault, t.elsewhere), ((0, 0), (13, 1)));
        assert_eq!(camera.status(), "3 frames dropped in 2 gaps");
    }

    #[test]
    fn the_camera_status_names_re_registrations_refits_and_stretches_of_lost_vision() {
        use vistr_detect::Degradation as D;
        assert_eq!(CameraTally::default().status(), "ok");
        let mut c = CameraTally::default();
        let moved = |seen| with(Some(D::CameraMoved { registered: (0, 0), seen }), false);
        for k in 0..40u64 {
            let mut r = match k {
                0..5 => moved(Some((2, 1))),
                5..20 => with(None, false),
                20..30 => moved(None),
                30 => with(Some(D::EmptyMask), false),
                // None of a labelled mask's robot ids: the tracker lost the robot too.
                31 => with(Some(D::ObjectsAbsent { ids: "1,3".parse().unwrap() }), false),
                _ => with(None, false),
            };
            r.camera_shift = if (5..30).contains(&k) { (2, 1) } else { (0, 0) };
            r.vision_lost = (22..25).contains(&k) || (27..29).contains(&k);
            c.add(k, &r);
        }
        assert!(!c.is_ok());
        assert_eq!((c.moving, c.unexplained, c.tracker_lost), (5, 10, 2));
        assert_eq!(c.vision_lost, (5, 2));
        assert_eq!(c.registrations, vec![(5, (2, 1)), (30, (0, 0))]);
        assert_eq!(
            c.status(),
            "camera moved by (2, 1) px: re-registered at frame 5; camera back in place at frame 30; \
             camera moving 5 frames; camera moved: refit (10 frames); tracker lost 2 frames; vision lost 2 times (5 frames)"
        );
    }
}
