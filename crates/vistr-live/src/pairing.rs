//! Pairing each camera mask with the angles the controller reported at its capture time.
//!
//! A mask carries its capture time (camera clock, seconds); encoder readings carry theirs
//! (controller clock), at any rate (250 Hz against a 30 fps camera is common). A reading's
//! time plus [`PairingSettings::offset_s`] is its time on the camera clock; both clocks are
//! assumed synchronised (PTP, NTP), and the offset only corrects a known constant difference
//! (another epoch, a fixed transport delay stamped in).
//!
//! The rule, for a mask at time `t`, with `left` the latest reading at a time `<= t` and
//! `right` the earliest at a time `>= t` (camera clock):
//!
//! - a reading at exactly `t` gives its angles bit for bit, with no arithmetic: with the
//!   encoder sampled at the camera's timestamps, as in a recording, each mask gets exactly
//!   its row of the dataset;
//! - otherwise, if both exist with `t - left <= max_skew_s` and `right - t <= max_skew_s`,
//!   the angles are interpolated linearly in time between them;
//! - otherwise the frame is degraded, `encoder_stale` ([`Paired::Stale`], with both skews
//!   where the readings exist): it is not tested.
//!
//! Readings may arrive out of order: one older than the latest is put in its place, unless a
//! mask at or after its time was already paired (its pairing would have changed: the reading
//! is refused, [`ReadingRefusal::OutOfOrder`]). An exact duplicate of a held reading (same
//! time, same angles: an MQTT QoS 1 redelivery) is ignored and said so
//! ([`ReadingOutcome::Duplicate`]); a wrong joint count, a non-finite time or angle, or a held
//! reading's time with other angles is refused with its reason ([`ReadingRefusal`]). Mask
//! times must not go backwards.
//!
//! Online, [`Pairer::pair`] answers `None` while no reading at or after `t` has arrived
//! (the caller waits for more readings); [`Pairer::pair_now`] decides with what has arrived
//! (at the stream's end, or when a wait times out), and a missing right side is then stale.
//! Only the readings a later mask can still need are held: the latest at or before the last
//! mask's time, and those after it, and none older than the latest by more than
//! [`READING_HISTORY_S`] (a stalled camera does not make them pile up). The state is serde-serialisable, for checkpoints.
//!
//! docs/pairing.md is the same rule for users.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Readings older than the latest by more than this (seconds) are let go even before a
/// mask passes them: a stalled camera leaves at most this much of them held.
pub const READING_HISTORY_S: f64 = 10.0;

/// How readings are put on the camera clock, and how far from a mask they may be.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairingSettings {
    /// A mask whose nearest reading on either side is further than this (seconds) is stale.
    /// One frame period is the usual choice ([`PairingSettings::one_frame`]).
    pub max_skew_s: f64,
    /// Added to each reading's time (controller clock) to put it on the camera clock
    /// (seconds). The clocks are assumed synchronised; this corrects a known constant
    /// difference only. 0 when both stamp the same clock.
    pub offset_s: f64,
}

impl PairingSettings {
    /// A skew of one frame period at `frames_per_s`, and no clock offset.
    #[must_use]
    pub fn one_frame(frames_per_s: f64) -> Self {
        Self { max_skew_s: 1.0 / frames_per_s, offset_s: 0.0 }
    }

    /// Checks the ranges: a finite skew `> 0`, a finite offset.
    ///
    /// # Errors
    /// [`PairingError::Setting`] naming the first setting out of its range, with its value.
    pub fn check(&self) -> Result<(), PairingError> {
        if !(self.max_skew_s.is_finite() && self.max_skew_s > 0.0) {
            return Err(PairingError::Setting {
                name: "pairing.max_skew_s",
                value: self.max_skew_s,
                reason: "must be finite and > 0",
            });
        }
        if !self.offset_s.is_finite() {
            return Err(PairingError::Setting {
                name: "pairing.offset_s",
                value: self.offset_s,
                reason: "must be finite",
            });
        }
        Ok(())
    }
}

/// What the pairer refuses (readings aside: see [`ReadingRefusal`]).
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum PairingError {
    /// A setting outside its range.
    #[error("setting {name} = {value}: {reason}")]
    Setting {
        /// The setting, as its field is spelled.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// A pairer for no joints.
    #[error("a pairer needs at least one joint")]
    NoJoints,
    /// A mask time that is NaN or infinite.
    #[error("mask time {time_s} is not finite")]
    NonFiniteMaskTime {
        /// The time given.
        time_s: f64,
    },
    /// A mask time earlier than the previous mask's.
    #[error("mask time {time_s} s is earlier than the previous mask's, {previous_s} s")]
    MaskBackwards {
        /// The previous mask's time.
        previous_s: f64,
        /// The time given.
        time_s: f64,
    },
    /// A checkpoint whose state no pairer could have reached.
    #[error("pairer checkpoint refused: {0}")]
    Checkpoint(String),
}

/// Why a reading was refused. The pairer is unchanged by it and carries on.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum ReadingRefusal {
    /// A reading older than one already received, at or before a mask already paired.
    #[error("reading at {time_s} s comes after one at {previous_s} s and a mask already paired after its time")]
    OutOfOrder {
        /// The latest reading's time (controller clock, as received).
        previous_s: f64,
        /// This reading's time (controller clock).
        time_s: f64,
    },
    /// A reading at the time of one already received, with other angles.
    #[error("reading at {time_s} s repeats a received reading's time with other angles")]
    Conflict {
        /// The time (controller clock).
        time_s: f64,
    },
    /// Another number of angles than the cell has joints.
    #[error("reading has {got} angles for {expected} joints")]
    JointCount {
        /// Angles given.
        got: usize,
        /// The cell's joints.
        expected: usize,
    },
    /// A NaN or infinite time or angle (or a time the clock offset takes out of range).
    #[error("reading's {} is {value}", quantity(*joint))]
    NonFinite {
        /// The angle's index, `None` for the time.
        joint: Option<usize>,
        /// The value given.
        value: f64,
    },
}

impl ReadingRefusal {
    /// A short tag for CSV columns and status lines.
    #[must_use]
    pub fn tag(&self) -> &'static str {
        match self {
            Self::OutOfOrder { .. } => "reading_out_of_order",
            Self::Conflict { .. } => "reading_conflict",
            Self::JointCount { .. } => "reading_joint_count",
            Self::NonFinite { .. } => "reading_non_finite",
        }
    }
}

/// What became of a reading that was not refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadingOutcome {
    /// Held for pairing.
    Accepted,
    /// An exact repeat (time and angles) of a reading still held: ignored.
    Duplicate,
}

/// A mask's pairing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Paired {
    /// The reported angles at the mask's time: a reading's own at an equal time, else
    /// interpolated linearly between the readings either side.
    Angles(Vec<f64>),
    /// No reading within the skew on one side or both (`encoder_stale`): the frame is not
    /// tested.
    Stale {
        /// Mask time minus the latest reading's before it, `None` if there is none.
        before_s: Option<f64>,
        /// The earliest reading's time after the mask minus the mask's, `None` if none has
        /// arrived.
        after_s: Option<f64>,
    },
}

impl Paired {
    /// The tag of a stale frame's degradation.
    pub const STALE_TAG: &'static str = "encoder_stale";

    /// The angles, `None` when stale.
    #[must_use]
    pub fn angles(&self) -> Option<&[f64]> {
        match self {
            Self::Angles(angles) => Some(angles),
            Self::Stale { .. } => None,
        }
    }
}

/// One reading as received (controller clock).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Reading {
    time_s: f64,
    angles: Vec<f64>,
}

/// Pairs masks with readings, online (the module documentation has the rule).
///
/// Deserialising re-checks the state (settings, readings in order, joint counts), so a
/// corrupted checkpoint is refused rather than resumed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PairerState")]
pub struct Pairer {
    joints: usize,
    settings: PairingSettings,
    /// The readings still needed, in increasing time.
    readings: VecDeque<Reading>,
    /// The last mask's time.
    last_mask_s: Option<f64>,
}

/// The serialised form, checked into a [`Pairer`].
#[derive(Deserialize)]
struct PairerState {
    joints: usize,
    settings: PairingSettings,
    readings: Vec<Reading>,
    last_mask_s: Option<f64>,
}

impl TryFrom<PairerState> for Pairer {
    type Error = PairingError;

    fn try_from(state: PairerState) -> Result<Self, PairingError> {
        let mut pairer = Self::new(state.joints, state.settings)?;
        if state.readings.windows(2).any(|w| w[0].time_s >= w[1].time_s) {
            return Err(PairingError::Checkpoint("readings held out of order".into()));
        }
        for reading in &state.readings {
            match pairer.push_reading(reading.time_s, &reading.angles) {
                Ok(ReadingOutcome::Accepted) => {}
                Ok(ReadingOutcome::Duplicate) => {
                    return Err(PairingError::Checkpoint(format!("reading at {} s held twice", reading.time_s)));
                }
                Err(refusal) => return Err(PairingError::Checkpoint(refusal.to_string())),
            }
        }
        if let Some(time_s) = state.last_mask_s {
            pairer.check_mask_time(time_s)?;
        }
        pairer.last_mask_s = state.last_mask_s;
        Ok(pairer)
    }
}

/// A mask's pairing, or what is known while the right side has not arrived.
enum Decision {
    Paired(Paired),
    /// No reading at or after the mask's time yet; the skew to the left one, if any.
    Waiting {
        before_s: Option<f64>,
    },
}

impl Pairer {
    /// A pairer for readings of `joints` angles.
    ///
    /// # Errors
    /// Settings out of range, or no joints.
    pub fn new(joints: usize, settings: PairingSettings) -> Result<Self, PairingError> {
        settings.check()?;
        if joints == 0 {
            return Err(PairingError::NoJoints);
        }
        Ok(Self { joints, settings, readings: VecDeque::new(), last_mask_s: None })
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> PairingSettings {
        self.settings
    }

    /// The number of joints.
    #[must_use]
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// The latest accepted reading's time on the camera clock (offset added).
    #[must_use]
    pub fn latest_reading_s(&self) -> Option<f64> {
        self.readings.back().map(|r| self.camera_time(r))
    }

    /// The last mask's time (given to [`Pairer::pair`] or [`Pairer::pair_now`]).
    #[must_use]
    pub fn last_mask_s(&self) -> Option<f64> {
        self.last_mask_s
    }

    /// How many readings are held: at most one at or before the last mask's time, and
    /// those received after it.
    #[must_use]
    pub fn buffered(&self) -> usize {
        self.readings.len()
    }

    /// Receives a reading: its time on the controller clock and its angles in joint order.
    ///
    /// # Errors
    /// A wrong joint count, a non-finite time or angle, a held reading's time with other
    /// angles, or a time older than the latest reading's and not after the last mask's (an
    /// exact repeat of a held reading is [`ReadingOutcome::Duplicate`] instead).
    pub fn push_reading(&mut self, time_s: f64, angles: &[f64]) -> Result<ReadingOutcome, ReadingRefusal> {
        if angles.len() != self.joints {
            return Err(ReadingRefusal::JointCount { got: angles.len(), expected: self.joints });
        }
        if !(time_s.is_finite() && (time_s + self.settings.offset_s).is_finite()) {
            return Err(ReadingRefusal::NonFinite { joint: None, value: time_s });
        }
        if let Some(joint) = angles.iter().position(|a| !a.is_finite()) {
            return Err(ReadingRefusal::NonFinite { joint: Some(joint), value: angles[joint] });
        }
        if let Some(latest) = self.readings.back()
            && time_s <= latest.time_s
        {
            let held = self.readings.partition_point(|r| r.time_s < time_s);
            if let Some(r) = self.readings.get(held)
                && r.time_s.to_bits() == time_s.to_bits()
            {
                return if same_bits(&r.angles, angles) {
                    Ok(ReadingOutcome::Duplicate)
                } else {
                    Err(ReadingRefusal::Conflict { time_s })
                };
            }
            // Delivered late, it is still used if no mask was paired after its time: the
            // pairing of no decided mask would have changed.
            if self.last_mask_s.is_some_and(|mask_s| time_s + self.settings.offset_s <= mask_s) {
                return Err(ReadingRefusal::OutOfOrder { previous_s: latest.time_s, time_s });
            }
            self.readings.insert(held, Reading { time_s, angles: angles.to_vec() });
            return Ok(ReadingOutcome::Accepted);
        }
        self.readings.push_back(Reading { time_s, angles: angles.to_vec() });
        // A camera that stalls must not make the readings pile up: those far older than the
        // latest can pair no mask still to come but one that late, which would be stale.
        while self.readings.len() > 1 && self.readings[0].time_s < time_s - READING_HISTORY_S {
            self.readings.pop_front();
        }
        Ok(ReadingOutcome::Accepted)
    }

    /// Pairs the mask captured at `mask_time_s` (camera clock), or answers `None` while no
    /// reading at or after that time has arrived: the caller waits for more readings and
    /// asks again (or calls [`Pairer::pair_now`]).
    ///
    /// # Errors
    /// A non-finite mask time, or one earlier than the previous mask's.
    pub fn pair(&mut self, mask_time_s: f64) -> Result<Option<Paired>, PairingError> {
        Ok(match self.decide(mask_time_s)? {
            Decision::Paired(paired) => Some(paired),
            Decision::Waiting { .. } => None,
        })
    }

    /// Pairs the mask captured at `mask_time_s` with the readings received so far: at the
    /// stream's end or when a wait times out. Without a reading at or after the mask's time
    /// the frame is stale (`after_s: None`).
    ///
    /// # Errors
    /// A non-finite mask time, or one earlier than the previous mask's.
    pub fn pair_now(&mut self, mask_time_s: f64) -> Result<Paired, PairingError> {
        Ok(match self.decide(mask_time_s)? {
            Decision::Paired(paired) => paired,
            Decision::Waiting { before_s } => Paired::Stale { before_s, after_s: None },
        })
    }

    fn camera_time(&self, reading: &Reading) -> f64 {
        reading.time_s + self.settings.offset_s
    }

    fn check_mask_time(&self, t: f64) -> Result<(), PairingError> {
        if !t.is_finite() {
            return Err(PairingError::NonFiniteMaskTime { time_s: t });
        }
        match self.last_mask_s {
            Some(previous_s) if t < previous_s => Err(PairingError::MaskBackwards { previous_s, time_s: t }),
            _ => Ok(()),
        }
    }

    /// Records the mask's time, drops the readings no later mask needs, and decides.
    fn decide(&mut self, t: f64) -> Result<Decision, PairingError> {
        self.check_mask_time(t)?;
        self.last_mask_s = Some(t);
        // Adding the offset rounds monotonically, so camera times are in order too.
        let at_or_before = self.readings.partition_point(|r| self.camera_time(r) <= t);
        if at_or_before > 1 {
            self.readings.drain(..at_or_before - 1);
        }
        let (left, right) = match at_or_before {
            0 => (None, self.readings.front()),
            _ => (self.readings.front(), self.readings.get(1)),
        };
        let left_time = left.map(|r| self.camera_time(r));
        if let (Some(reading), Some(time)) = (left, left_time)
            && time >= t
        {
            return Ok(Decision::Paired(Paired::Angles(reading.angles.clone())));
        }
        let before_s = left_time.map(|time| t - time);
        let Some(right) = right else {
            return Ok(Decision::Waiting { before_s });
        };
        let right_time = self.camera_time(right);
        let after_s = right_time - t;
        let skew = self.settings.max_skew_s;
        Ok(Decision::Paired(match (left, left_time, before_s) {
            (Some(left), Some(left_time), Some(before)) if before <= skew && after_s <= skew => {
                let w = before / (right_time - left_time);
                Paired::Angles(left.angles.iter().zip(&right.angles).map(|(&a, &b)| a + w * (b - a)).collect())
            }
            _ => Paired::Stale { before_s, after_s: Some(after_s) },
        }))
    }
}

/// "time", or "angle j".
fn quantity(joint: Option<usize>) -> String {
    joint.map_or_else(|| "time".to_owned(), |j| format!("angle {j}"))
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;

    const FPS: f64 = 30.0;
    const HZ: f64 = 250.0;

    fn pairer(joints: usize) -> Pairer {
        Pairer::new(joints, PairingSettings::one_frame(FPS)).unwrap()
    }

    /// Feeds the masks online: each waits (`pair` answering `None`) while readings remain to
    /// arrive, and is decided with `pair_now` once they are exhausted.
    fn run_online(pairer: &mut Pairer, readings: &[(f64, Vec<f64>)], masks: &[f64]) -> Vec<Paired> {
        let mut next = 0;
        let mut out = Vec::new();
        for &t in masks {
            loop {
                if let Some(paired) = pairer.pair(t).unwrap() {
                    out.push(paired);
                    break;
                }
                let Some((time, angles)) = readings.get(next) else {
                    out.push(pairer.pair_now(t).unwrap());
                    break;
                };
                assert_eq!(pairer.push_reading(*time, angles), Ok(ReadingOutcome::Accepted));
                next += 1;
            }
        }
        out
    }

    fn stream(times: impl Iterator<Item = f64>, angles: impl Fn(f64) -> Vec<f64>) -> Vec<(f64, Vec<f64>)> {
        times.map(|t| (t, angles(t))).collect()
    }

    fn six_joints(t: f64) -> Vec<f64> {
        (0..6).map(|j| (1.3 * t + 0.7 * j as f64).sin() * 0.9 + 0.1 / (j as f64 + 3.0)).collect()
    }

    fn expect_angles(paired: &Paired) -> &[f64] {
        paired.angles().unwrap_or_else(|| panic!("stale: {paired:?}"))
    }

    #[test]
    fn a_reading_at_the_mask_time_is_returned_bit_for_bit() {
        // A 30 fps recording: times as the dataset's CSV holds them, both as "%.6f" and as
        // the writer's shortest form of k/30.
        let printed: [fn(usize) -> String; 2] =
            [|k| format!("{:.6}", k as f64 / FPS), |k| format!("{}", k as f64 / FPS)];
        for print in printed {
            let times: Vec<f64> = (0..900).map(|k| print(k).parse().unwrap()).collect();
            let readings = stream(times.iter().copied(), six_joints);
            let paired = run_online(&mut pairer(6), &readings, &times);
            assert_eq!(paired.len(), times.len());
            for ((_, row), paired) in readings.iter().zip(&paired) {
                assert!(same_bits(expect_angles(paired), row), "{paired:?} is not {row:?}");
            }
            // All readings first (less than READING_HISTORY_S of them), then the masks: the
            // same rows.
            let mut batch = pairer(6);
            for (time, row) in &readings[..290] {
                assert_eq!(batch.push_reading(*time, row), Ok(ReadingOutcome::Accepted));
            }
            for (&t, (_, row)) in times.iter().zip(&readings[..290]) {
                assert!(same_bits(expect_angles(&batch.pair(t).unwrap().unwrap()), row));
            }
        }
    }

    #[test]
    fn a_linear_signal_at_250_hz_is_interpolated_exactly_at_30_fps() {
        let line = |t: f64| vec![0.25 + 1.5 * t, -2.0 * t, 3.0 - 0.125 * t];
        let readings = stream((0..2500).map(|k| k as f64 / HZ), line);
        let masks: Vec<f64> = (0..290).map(|k| 0.0013 + k as f64 / FPS).collect();
        let paired = run_online(&mut pairer(3), &readings, &masks);
        for (&t, paired) in masks.iter().zip(&paired) {
            for (got, want) in expect_angles(paired).iter().zip(line(t)) {
                assert!((got - want).abs() <= 1e-12, "at {t}: {got} against {want}");
            }
        }
    }

    #[test]
    fn a_sinusoid_at_250_hz_is_within_the_linear_interpolation_bound() {
        // |error| <= h²/8 · max|a''| for linear interpolation over steps of h.
        let omega = 2.0 * std::f64::consts::PI * 1.7;
        let amplitude = 0.8;
        let bound = (1.0 / HZ).powi(2) / 8.0 * amplitude * omega * omega;
        let signal = |t: f64| vec![amplitude * (omega * t).sin(), amplitude * (omega * t).cos()];
        let readings = stream((0..2500).map(|k| k as f64 / HZ), signal);
        let masks: Vec<f64> = (0..299).map(|k| 0.011 + k as f64 / FPS).collect();
        let paired = run_online(&mut pairer(2), &readings, &masks);
        let mut worst: f64 = 0.0;
        for (&t, paired) in masks.iter().zip(&paired) {
            for (got, want) in expect_angles(paired).iter().zip(signal(t)) {
                worst = worst.max((got - want).abs());
            }
        }
        assert!(worst <= bound + 1e-15, "worst error {worst} above the bound {bound}");
        assert!(worst > bound / 100.0, "worst error {worst}: is this interpolation at all?");
    }

    #[test]
    fn a_mask_without_a_reading_near_it_on_either_side_is_stale() {
        let mut p = Pairer::new(1, PairingSettings { max_skew_s: 0.25, offset_s: 0.0 }).unwrap();
        // Nothing received: undecidable, then stale on both sides.
        assert_eq!(p.pair(0.0), Ok(None));
        assert_eq!(p.pair_now(0.0), Ok(Paired::Stale { before_s: None, after_s: None }));
        // Only a right side: decidable, stale.
        p.push_reading(1.0, &[1.0]).unwrap();
        assert_eq!(p.pair(0.5), Ok(Some(Paired::Stale { before_s: None, after_s: Some(0.5) })));
        // Only a left side: waits, then stale at the stream's end.
        assert_eq!(p.pair(1.125), Ok(None));
        assert_eq!(p.pair_now(1.125), Ok(Paired::Stale { before_s: Some(0.125), after_s: None }));
        // The right side arrives: the same time is decided by interpolation.
        p.push_reading(1.25, &[2.0]).unwrap();
        assert_eq!(p.pair(1.125), Ok(Some(Paired::Angles(vec![1.5]))));
        assert_eq!(Paired::STALE_TAG, "encoder_stale");
    }

    #[test]
    fn a_gap_larger_than_the_skew_is_stale_inside_and_exact_at_its_ends() {
        let mut p = Pairer::new(1, PairingSettings { max_skew_s: 0.25, offset_s: 0.0 }).unwrap();
        for (t, a) in [(0.0, 0.0), (1.0, 4.0), (1.5, 6.0)] {
            p.push_reading(t, &[a]).unwrap();
        }
        assert_eq!(p.pair(0.0), Ok(Some(Paired::Angles(vec![0.0]))));
        // Within the skew of the left side only.
        assert_eq!(p.pair(0.125), Ok(Some(Paired::Stale { before_s: Some(0.125), after_s: Some(0.875) })));
        assert_eq!(p.pair(0.5), Ok(Some(Paired::Stale { before_s: Some(0.5), after_s: Some(0.5) })));
        // Within the skew of the right side only.
        assert_eq!(p.pair(0.875), Ok(Some(Paired::Stale { before_s: Some(0.875), after_s: Some(0.125) })));
        assert_eq!(p.pair(1.0), Ok(Some(Paired::Angles(vec![4.0]))));
        // A gap of exactly twice the skew: its middle is within the skew of both sides.
        assert_eq!(p.pair(1.25), Ok(Some(Paired::Angles(vec![5.0]))));
    }

    #[test]
    fn readings_out_of_order_duplicated_miscounted_or_not_finite_are_refused_or_ignored() {
        let mut p = pairer(2);
        assert_eq!(p.push_reading(1.0, &[0.5, 0.25]), Ok(ReadingOutcome::Accepted));
        assert_eq!(p.push_reading(2.0, &[0.75, 0.5]), Ok(ReadingOutcome::Accepted));
        // A mask between the two is decided (stale: both readings are far from it).
        assert!(matches!(p.pair(1.75), Ok(Some(Paired::Stale { .. }))));
        let before = p.clone();
        let refusals = [
            (p.push_reading(1.5, &[0.0, 0.0]), "reading_out_of_order"),
            (p.push_reading(2.0, &[0.75, 0.0]), "reading_conflict"),
            (p.push_reading(3.0, &[0.75]), "reading_joint_count"),
            (p.push_reading(f64::NAN, &[0.75, 0.5]), "reading_non_finite"),
            (p.push_reading(3.0, &[0.75, f64::INFINITY]), "reading_non_finite"),
        ];
        for (result, tag) in &refusals {
            assert_eq!(result.as_ref().map_err(ReadingRefusal::tag), Err(*tag), "{result:?}");
        }
        assert_eq!(refusals[0].0, Err(ReadingRefusal::OutOfOrder { previous_s: 2.0, time_s: 1.5 }));
        assert_eq!(refusals[1].0, Err(ReadingRefusal::Conflict { time_s: 2.0 }));
        assert_eq!(refusals[2].0, Err(ReadingRefusal::JointCount { got: 1, expected: 2 }));
        assert!(matches!(refusals[3].0, Err(ReadingRefusal::NonFinite { joint: None, value }) if value.is_nan()));
        assert_eq!(refusals[4].0, Err(ReadingRefusal::NonFinite { joint: Some(1), value: f64::INFINITY }));
        assert_eq!(refusals[4].0.as_ref().unwrap_err().to_string(), "reading's angle 1 is inf");
        // Redeliveries of held readings, the latest or an earlier one, are duplicates.
        assert_eq!(p.push_reading(2.0, &[0.75, 0.5]), Ok(ReadingOutcome::Duplicate));
        assert_eq!(p.push_reading(1.0, &[0.5, 0.25]), Ok(ReadingOutcome::Duplicate));
        assert_eq!(p, before, "a refused or duplicate reading changes nothing");
        // Once a mask has passed, the readings before it are dropped: a redelivery of one is
        // out of order.
        assert_eq!(p.pair(2.0), Ok(Some(Paired::Angles(vec![0.75, 0.5]))));
        assert_eq!(p.push_reading(1.0, &[0.5, 0.25]), Err(ReadingRefusal::OutOfOrder { previous_s: 2.0, time_s: 1.0 }));
        assert_eq!(p.push_reading(2.0, &[0.75, 0.5]), Ok(ReadingOutcome::Duplicate));
    }

    #[test]
    fn a_late_reading_takes_its_place_while_no_mask_after_it_is_paired() {
        let mut p = pairer(1);
        assert_eq!(p.push_reading(0.0, &[0.0]), Ok(ReadingOutcome::Accepted));
        assert_eq!(p.push_reading(0.02, &[2.0]), Ok(ReadingOutcome::Accepted));
        // 0.01 arrives after 0.02: no mask was paired after 0.0, so it goes between them.
        assert_eq!(p.push_reading(0.01, &[1.0]), Ok(ReadingOutcome::Accepted));
        assert_eq!(p.push_reading(0.01, &[1.0]), Ok(ReadingOutcome::Duplicate));
        assert_eq!(p.pair(0.015), Ok(Some(Paired::Angles(vec![1.5]))));
        // Now a reading at or before 0.015 would change a decided pairing: refused.
        assert_eq!(p.push_reading(0.012, &[1.0]), Err(ReadingRefusal::OutOfOrder { previous_s: 0.02, time_s: 0.012 }));
        assert_eq!(p.push_reading(0.018, &[1.8]), Ok(ReadingOutcome::Accepted));
        let Ok(Some(Paired::Angles(angles))) = p.pair(0.019) else { panic!("paired") };
        assert!((angles[0] - 1.9).abs() < 1e-12, "{angles:?}");
    }

    #[test]
    fn mask_times_may_repeat_but_not_go_backwards() {
        let mut p = pairer(1);
        p.push_reading(0.0, &[1.0]).unwrap();
        assert_eq!(p.pair(0.5), Ok(None));
        assert_eq!(p.pair(0.5), Ok(None), "asking again after a wait");
        assert_eq!(p.pair(0.25), Err(PairingError::MaskBackwards { previous_s: 0.5, time_s: 0.25 }));
        assert_eq!(p.pair_now(0.25), Err(PairingError::MaskBackwards { previous_s: 0.5, time_s: 0.25 }));
        assert!(matches!(p.pair(f64::NAN), Err(PairingError::NonFiniteMaskTime { time_s }) if time_s.is_nan()));
        assert_eq!(p.pair(f64::INFINITY), Err(PairingError::NonFiniteMaskTime { time_s: f64::INFINITY }));
        assert_eq!(p.last_mask_s(), Some(0.5));
    }

    #[test]
    fn settings_out_of_range_are_refused_with_their_name_and_value() {
        let refused = |max_skew_s: f64, offset_s: f64| match Pairer::new(1, PairingSettings { max_skew_s, offset_s }) {
            Err(PairingError::Setting { name, value, .. }) => (name, value),
            other => panic!("{other:?}"),
        };
        assert_eq!(refused(0.0, 0.0), ("pairing.max_skew_s", 0.0));
        assert_eq!(refused(-0.1, 0.0), ("pairing.max_skew_s", -0.1));
        assert_eq!(refused(f64::INFINITY, 0.0), ("pairing.max_skew_s", f64::INFINITY));
        assert!(refused(f64::NAN, 0.0).1.is_nan());
        assert_eq!(refused(0.1, f64::NEG_INFINITY), ("pairing.offset_s", f64::NEG_INFINITY));
        assert_eq!(Pairer::new(0, PairingSettings::one_frame(FPS)), Err(PairingError::NoJoints));
        assert_eq!(
            PairingSettings::one_frame(0.0).check().map_err(|e| e.to_string()).unwrap_err(),
            "setting pairing.max_skew_s = inf: must be finite and > 0"
        );
    }

    #[test]
    fn the_offset_puts_readings_on_the_camera_clock() {
        let settings = PairingSettings { max_skew_s: 0.25, offset_s: -100.0 };
        let mut p = Pairer::new(1, settings).unwrap();
        p.push_reading(100.0, &[1.0]).unwrap();
        assert_eq!(p.latest_reading_s(), Some(0.0));
        assert_eq!(p.pair(0.125), Ok(None));
        p.push_reading(100.25, &[2.0]).unwrap();
        assert_eq!(p.pair(0.125), Ok(Some(Paired::Angles(vec![1.5]))));
        assert_eq!(p.pair(0.25), Ok(Some(Paired::Angles(vec![2.0]))));
        // Refusals speak of the reading's own (controller) time.
        assert_eq!(
            p.push_reading(100.0, &[1.0]),
            Err(ReadingRefusal::OutOfOrder { previous_s: 100.25, time_s: 100.0 })
        );
    }

    #[test]
    fn a_stalled_camera_leaves_ten_seconds_of_readings_held() {
        let mut p = pairer(6);
        for k in 0..250 * 60 {
            let t = k as f64 / HZ;
            assert_eq!(p.push_reading(t, &six_joints(t)), Ok(ReadingOutcome::Accepted));
        }
        assert_eq!(p.buffered(), 2501, "10 s at 250 Hz, both ends included");
        // The camera comes back: its mask pairs with the readings around it.
        expect_angles(&p.pair(59.99).unwrap().unwrap());
    }

    #[test]
    fn memory_stays_bounded_over_a_long_run() {
        let mut p = pairer(6);
        let mut next_mask = 0usize;
        let mut most = 0;
        let mut decided = 0;
        for k in 0..100_000usize {
            let t = k as f64 / HZ;
            assert_eq!(p.push_reading(t, &six_joints(t)), Ok(ReadingOutcome::Accepted));
            while let Some(paired) = p.pair(next_mask as f64 / FPS).unwrap() {
                expect_angles(&paired);
                next_mask += 1;
                decided += 1;
            }
            most = most.max(p.buffered());
        }
        assert_eq!(decided, (99_999.0 / HZ * FPS) as usize + 1);
        assert!(most <= 10, "{most} readings held at once");
    }

    #[test]
    fn a_checkpoint_resumes_identically() {
        let readings = stream((0..1000).map(|k| k as f64 / HZ), six_joints);
        let masks: Vec<f64> = (0..120).map(|k| 0.004 + k as f64 / FPS).collect();
        let mut first = pairer(6);
        let early = run_online(&mut first, &readings[..500], &masks[..50]);
        assert!(early.iter().all(|p| p.angles().is_some()));
        let json = serde_json::to_string(&first).unwrap();
        let mut resumed: Pairer = serde_json::from_str(&json).unwrap();
        assert_eq!(resumed, first);
        let held = readings.iter().position(|(t, _)| Some(*t) > first.latest_reading_s()).unwrap();
        let rest = &readings[held..];
        assert_eq!(run_online(&mut resumed, rest, &masks[50..]), run_online(&mut first, rest, &masks[50..]));
        assert_eq!(resumed, first);
    }

    #[test]
    fn a_corrupted_checkpoint_is_refused() {
        let mut p = pairer(1);
        p.push_reading(0.0, &[1.0]).unwrap();
        p.push_reading(0.5, &[2.0]).unwrap();
        let json = serde_json::to_string(&p).unwrap();
        let swapped = json.replace("\"time_s\":0.5", "\"time_s\":-0.5");
        assert_ne!(swapped, json);
        let error = serde_json::from_str::<Pairer>(&swapped).unwrap_err().to_string();
        assert!(error.contains("readings held out of order"), "{error}");
        let bad_skew = json.replace("\"max_skew_s\":", "\"max_skew_s\":-");
        let error = serde_json::from_str::<Pairer>(&bad_skew).unwrap_err().to_string();
        assert!(error.contains("pairing.max_skew_s"), "{error}");
    }
}
