//! A cell's messages as a broker delivers them, turned into frames in order, each paired
//! with the reported angles at its capture time.
//!
//! A broker delivers at least once and, across reconnections, not always in order. So:
//!
//! - **Duplicates** (a mask of a frame already received with the same time and PNG, a
//!   reading with the time and angles of one received recently) are ignored and counted.
//! - **Frames** are decided in frame order, from frame 0 (or, for a watch that joins a run
//!   already going, from the lowest frame received once the camera is `hold_s` ahead of it).
//!   Frame `k` waits for its mask and for a reading
//!   at or after its time ([`crate::pairing`]). A frame is decided without waiting further
//!   once the camera is [`ArrivalSettings::hold_s`] ahead of it (a mask received with a time
//!   that much later): its reading is then `encoder_stale`, or, when its mask never came,
//!   it is `mask_missing`, timed between its neighbours.
//! - **Refused** messages (a malformed payload, a wrong joint count, a NaN, a time going
//!   backwards, a frame repeated with another time or PNG) change nothing but the counts.
//!
//! Everything is decided from the messages alone, in the order received, never from a
//! clock: fed the same messages in the same order (a journal replayed after a crash), it
//! decides the same frames with the same values. Its state is serde-serialisable, for
//! checkpoints.

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};
use vistr_data::{AngleUnit, Mask, decode_mask_png_labels};
use vistr_detect::{Degradation, ModelInfo};

use crate::pairing::{Paired, Pairer, PairingError, PairingSettings, ReadingOutcome};
use crate::protocol::{MASK_HEADER_BYTES, Refusal, decode_mask, decode_reading};

/// Readings remembered to recognise a redelivery (4 s at 250 Hz).
const RECENT_READINGS: usize = 1024;
/// Frames remembered to recognise a redelivered mask.
const RECENT_FRAMES: usize = 256;

/// How long a frame may wait.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArrivalSettings {
    /// A frame is decided with what has arrived once a mask this much later (seconds,
    /// camera clock) has been received.
    pub hold_s: f64,
}

impl Default for ArrivalSettings {
    /// Half a second.
    fn default() -> Self {
        Self { hold_s: 0.5 }
    }
}

/// A frame decided: its mask's PNG and its reported angles (radians), or why it has none.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadyFrame {
    /// The frame's number.
    pub frame: u64,
    /// Its capture time (camera clock; interpolated for a missing mask).
    pub time_s: f64,
    /// The mask message as received (its PNG is [`ReadyFrame::png`]), `None` when no
    /// mask came for the frame.
    pub message: Option<Vec<u8>>,
    /// The reported angles at its time, radians, or the degradation that keeps it untested.
    pub reported: Result<Vec<f64>, Degradation>,
}

impl ReadyFrame {
    /// The mask's PNG file, `None` when no mask came.
    #[must_use]
    pub fn png(&self) -> Option<&[u8]> {
        self.message.as_deref().map(|m| &m[MASK_HEADER_BYTES..])
    }

    /// The frame's mask as the model `info` of cell `cell` (named in the messages) reads it:
    /// its size, and its object ids if the model's masks carry labels. Or why it has none: its
    /// PNG does not decode that way, or it never came.
    pub fn mask(&self, cell: &str, info: &ModelInfo) -> Result<Mask, Degradation> {
        match self.png() {
            Some(png) => {
                let name = format!("{cell}/mask frame {}", self.frame);
                decode_mask_png_labels(
                    std::path::Path::new(&name),
                    png,
                    info.height,
                    info.width,
                    info.object_ids.as_ref(),
                )
                .map_err(|e| Degradation::MaskUnreadable { reason: e.to_string() })
            }
            None => {
                Err(self.reported.clone().err().unwrap_or(Degradation::MaskUnreadable {
                    reason: format!("no mask came for frame {}", self.frame),
                }))
            }
        }
    }
}

/// What one message gave.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Outcome {
    /// Frames decided, in frame order.
    pub frames: Vec<ReadyFrame>,
    /// The message was refused, and why.
    pub refused: Option<Refusal>,
    /// The message was a duplicate and was ignored.
    pub duplicate: bool,
}

/// A mask received, its frame not decided yet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Pending {
    time_s: f64,
    /// The whole message, kept as received (no copy of its PNG).
    message: Vec<u8>,
}

impl Pending {
    fn png(&self) -> &[u8] {
        &self.message[MASK_HEADER_BYTES..]
    }
}

/// A cell's arrivals; see the [module docs](self).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arrivals {
    settings: ArrivalSettings,
    to_radians: f64,
    pairer: Pairer,
    /// The next frame to decide, once the first mask came.
    next_frame: Option<u64>,
    /// The last decided frame's time.
    last_time_s: Option<f64>,
    pending: BTreeMap<u64, Pending>,
    /// (frame, time bits, PNG length) of frames decided lately.
    recent_frames: VecDeque<(u64, u64, usize)>,
    /// (time bits, angle bits) of readings received lately.
    recent_readings: VecDeque<Vec<u64>>,
}

impl Arrivals {
    /// The arrivals of a cell with `joints` joints whose readings are in `unit`.
    ///
    /// # Errors
    /// Pairing settings out of range, or no joints.
    pub fn new(
        joints: usize,
        unit: AngleUnit,
        pairing: PairingSettings,
        settings: ArrivalSettings,
    ) -> Result<Self, PairingError> {
        if !(settings.hold_s.is_finite() && settings.hold_s > 0.0) {
            return Err(PairingError::Setting {
                name: "arrivals.hold_s",
                value: settings.hold_s,
                reason: "must be finite and > 0",
            });
        }
        Ok(Self {
            settings,
            to_radians: unit.to_radians(),
            pairer: Pairer::new(joints, pairing)?,
            next_frame: None,
            last_time_s: None,
            pending: BTreeMap::new(),
            recent_frames: VecDeque::new(),
            recent_readings: VecDeque::new(),
        })
    }

    /// Masks received whose frames are not decided yet.
    #[must_use]
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// The next frame to decide.
    #[must_use]
    pub fn next_frame(&self) -> Option<u64> {
        self.next_frame
    }

    /// A mask message (kept as it is until its frame is decided).
    pub fn push_mask(&mut self, payload: Vec<u8>) -> Outcome {
        let (frame, time_s, png_len) = match decode_mask(&payload) {
            Ok(message) => (message.frame, message.time_s, message.png.len()),
            Err(refusal) => return refused(refusal),
        };
        if let Some(held) = self.pending.get(&frame) {
            return if held.time_s.to_bits() == time_s.to_bits() && held.png() == &payload[MASK_HEADER_BYTES..] {
                duplicate()
            } else {
                refused(Refusal::new(
                    "mask_frame_repeated",
                    format!("frame {frame} came again with another time or PNG"),
                ))
            };
        }
        if self.next_frame.is_some_and(|next| frame < next) {
            let seen =
                self.recent_frames.iter().any(|&(f, t, len)| f == frame && t == time_s.to_bits() && len == png_len);
            return if seen {
                duplicate()
            } else {
                refused(Refusal::new(
                    "mask_frame_repeated",
                    format!("frame {frame} was already decided (the next is {})", self.next_frame.unwrap_or(0)),
                ))
            };
        }
        // Times must not go backwards against the frames either side.
        let before = self.pending.range(..frame).next_back().map(|(_, p)| p.time_s).or(self.last_time_s);
        let after = self.pending.range(frame..).next().map(|(&f, p)| (f, p.time_s));
        if let Some(previous_s) = before.filter(|&b| time_s < b) {
            return refused(Refusal::new(
                "mask_time_backwards",
                format!("frame {frame} at {time_s} s is earlier than the frame before it, at {previous_s} s"),
            ));
        }
        if let Some((later, later_s)) = after.filter(|&(_, a)| time_s > a) {
            return refused(Refusal::new(
                "mask_time_backwards",
                format!("frame {frame} at {time_s} s is later than frame {later}, at {later_s} s"),
            ));
        }
        self.pending.insert(frame, Pending { time_s, message: payload });
        Outcome { frames: self.advance(false), ..Outcome::default() }
    }

    /// A reading message.
    pub fn push_reading(&mut self, payload: &[u8]) -> Outcome {
        let (time_s, mut angles) = match decode_reading(payload, self.pairer.joints()) {
            Ok(reading) => reading,
            Err(refusal) => return refused(refusal),
        };
        let key: Vec<u64> = std::iter::once(time_s).chain(angles.iter().copied()).map(f64::to_bits).collect();
        if self.recent_readings.contains(&key) {
            return duplicate();
        }
        for angle in &mut angles {
            *angle *= self.to_radians;
        }
        match self.pairer.push_reading(time_s, &angles) {
            Ok(ReadingOutcome::Duplicate) => duplicate(),
            Ok(ReadingOutcome::Accepted) => {
                if self.recent_readings.len() == RECENT_READINGS {
                    self.recent_readings.pop_front();
                }
                self.recent_readings.push_back(key);
                Outcome { frames: self.advance(false), ..Outcome::default() }
            }
            Err(refusal) => refused(Refusal::new(refusal.tag(), refusal.to_string())),
        }
    }

    /// Decides every frame received, with what has arrived: at a graceful stop.
    pub fn flush(&mut self) -> Vec<ReadyFrame> {
        self.advance(true)
    }

    /// Decides the frames that can be decided; `now` decides them all.
    fn advance(&mut self, now: bool) -> Vec<ReadyFrame> {
        let mut ready = Vec::new();
        if self.next_frame.is_none() {
            // The stream starts at frame 0, or, joined mid-run, at the lowest frame received
            // once the camera is far enough ahead for an earlier one not to be on its way.
            let Some((&first, p)) = self.pending.first_key_value() else { return ready };
            let newest_s = self.pending.last_key_value().map_or(f64::NEG_INFINITY, |(_, p)| p.time_s);
            if !(first == 0 || now || newest_s - p.time_s >= self.settings.hold_s) {
                return ready;
            }
            self.next_frame = Some(first);
        }
        while let (Some(next), Some((&first, _))) = (self.next_frame, self.pending.first_key_value()) {
            let newest_s = self.pending.last_key_value().map_or(f64::NEG_INFINITY, |(_, p)| p.time_s);
            if first == next {
                let time_s = self.pending[&first].time_s;
                let paired = match self.pairer.pair(time_s).expect("mask times are checked on arrival") {
                    Some(paired) => paired,
                    None if now || newest_s - time_s >= self.settings.hold_s => {
                        self.pairer.pair_now(time_s).expect("mask times are checked on arrival")
                    }
                    None => break,
                };
                let pending = self.pending.remove(&first).expect("pending");
                let reported = match paired {
                    Paired::Angles(angles) => Ok(angles),
                    Paired::Stale { before_s, after_s } => Err(Degradation::EncoderStale { before_s, after_s }),
                };
                self.remember_frame(first, time_s, pending.png().len());
                ready.push(ReadyFrame { frame: first, time_s, message: Some(pending.message), reported });
                self.decided(first, time_s);
            } else {
                // Frames next..first never came: decided once the camera is far enough ahead.
                let first_s = self.pending[&first].time_s;
                let missing = first - next;
                let (from_s, step) = match self.last_time_s {
                    Some(last) => (last, (first_s - last) / (missing + 1) as f64),
                    None => (first_s, 0.0),
                };
                let gap_s = from_s + step;
                if !(now || newest_s - gap_s >= self.settings.hold_s) {
                    break;
                }
                for k in 0..missing {
                    let time_s = from_s + step * (k + 1) as f64;
                    ready.push(ReadyFrame {
                        frame: next + k,
                        time_s,
                        message: None,
                        reported: Err(Degradation::MaskUnreadable {
                            reason: format!("mask_missing: no mask came for frame {}", next + k),
                        }),
                    });
                }
                self.next_frame = Some(first);
            }
        }
        ready
    }

    fn decided(&mut self, frame: u64, time_s: f64) {
        self.next_frame = Some(frame + 1);
        self.last_time_s = Some(time_s);
    }

    fn remember_frame(&mut self, frame: u64, time_s: f64, png_len: usize) {
        if self.recent_frames.len() == RECENT_FRAMES {
            self.recent_frames.pop_front();
        }
        self.recent_frames.push_back((frame, time_s.to_bits(), png_len));
    }
}

fn refused(refusal: Refusal) -> Outcome {
    Outcome { refused: Some(refusal), ..Outcome::default() }
}

fn duplicate() -> Outcome {
    Outcome { duplicate: true, ..Outcome::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{encode_mask, encode_reading};

    const FPS: f64 = 30.0;

    fn arrivals() -> Arrivals {
        Arrivals::new(1, AngleUnit::Rad, PairingSettings::one_frame(FPS), ArrivalSettings::default()).unwrap()
    }

    fn t(frame: u64) -> f64 {
        frame as f64 / FPS
    }

    fn mask(frame: u64) -> Vec<u8> {
        encode_mask(frame, t(frame), &[frame as u8; 3])
    }

    fn reading(frame: u64) -> Vec<u8> {
        encode_reading(t(frame), &[frame as f64])
    }

    fn frames(outcomes: &[Outcome]) -> Vec<(u64, Option<f64>)> {
        outcomes.iter().flat_map(|o| &o.frames).map(|f| (f.frame, f.reported.as_ref().ok().map(|a| a[0]))).collect()
    }

    #[test]
    fn readings_at_the_mask_times_give_each_frame_its_row_whatever_arrives_first() {
        let mut a = arrivals();
        let mut out = vec![a.push_reading(&reading(0)), a.push_mask(mask(0)), a.push_mask(mask(1))];
        out.push(a.push_reading(&reading(1)));
        assert_eq!(frames(&out), [(0, Some(0.0)), (1, Some(1.0))]);
    }

    #[test]
    fn the_first_frames_out_of_order_or_a_run_joined_mid_way_start_where_they_should() {
        let mut a = arrivals();
        let mut out = vec![a.push_reading(&reading(0)), a.push_reading(&reading(1)), a.push_mask(mask(1))];
        assert_eq!(frames(&out), [], "frame 1 waits for frame 0");
        out.push(a.push_mask(mask(0)));
        assert_eq!(frames(&out), [(0, Some(0.0)), (1, Some(1.0))]);
        let mut joined = arrivals();
        let mut out: Vec<Outcome> =
            (100..=114).flat_map(|k| [joined.push_reading(&reading(k)), joined.push_mask(mask(k))]).collect();
        assert_eq!(frames(&out), [], "less than hold_s of frames");
        out.push(joined.push_reading(&reading(116)));
        out.push(joined.push_mask(mask(116)));
        assert_eq!(frames(&out).first(), Some(&(100, Some(100.0))));
    }

    #[test]
    fn duplicates_are_ignored_and_out_of_order_masks_wait_for_their_turn() {
        let mut a = arrivals();
        let mut out = Vec::new();
        for k in 0..4 {
            out.push(a.push_reading(&reading(k)));
        }
        out.push(a.push_mask(mask(0)));
        out.push(a.push_mask(mask(2)));
        assert_eq!(frames(&out), [(0, Some(0.0))], "frame 2 waits for frame 1");
        out.push(a.push_mask(mask(1)));
        out.push(a.push_mask(mask(1)));
        out.push(a.push_mask(mask(0)));
        out.push(a.push_reading(&reading(3)));
        assert_eq!(frames(&out), [(0, Some(0.0)), (1, Some(1.0)), (2, Some(2.0))]);
        assert_eq!(out.iter().filter(|o| o.duplicate).count(), 3);
        assert!(out.iter().all(|o| o.refused.is_none()));
    }

    #[test]
    fn a_missing_mask_or_a_silent_encoder_is_decided_once_the_camera_is_ahead() {
        // A hold of 14.7 frames: no time difference is on the edge.
        let settings = ArrivalSettings { hold_s: 0.49 };
        let mut a = Arrivals::new(1, AngleUnit::Rad, PairingSettings::one_frame(FPS), settings).unwrap();
        let mut out = vec![a.push_reading(&reading(0)), a.push_mask(mask(0))];
        // Frame 1 never comes; the encoder falls silent after frame 3.
        for k in 2..=3 {
            out.push(a.push_reading(&reading(k)));
            out.push(a.push_mask(mask(k)));
        }
        assert_eq!(frames(&out), [(0, Some(0.0))]);
        for k in 4..=20 {
            out.push(a.push_mask(mask(k)));
        }
        // Frame 1 is missing, 2 and 3 paired, 4 and 5 stale.
        let decided = frames(&out);
        assert_eq!(&decided[..4], [(0, Some(0.0)), (1, None), (2, Some(2.0)), (3, Some(3.0))]);
        assert_eq!(decided.len(), 6, "{decided:?}");
        let missing = &out.iter().flat_map(|o| &o.frames).nth(1).unwrap();
        assert!(missing.message.is_none() && (missing.time_s - t(1)).abs() < 1e-12);
        let stale = out.iter().flat_map(|o| &o.frames).nth(4).unwrap();
        assert!(matches!(stale.reported, Err(Degradation::EncoderStale { after_s: None, .. })));
        assert_eq!(a.flush().len(), 15);
        assert_eq!(a.pending(), 0);
    }

    #[test]
    fn bad_messages_are_refused_and_change_nothing() {
        let mut a = arrivals();
        a.push_reading(&reading(0));
        a.push_mask(mask(0));
        a.push_mask(mask(2));
        let before = a.clone();
        let tags: Vec<&str> = [
            a.push_mask(vec![1, 2, 3]),
            a.push_mask(encode_mask(3, f64::NAN, &[])),
            a.push_mask(encode_mask(0, 9.0, &[0; 3])),
            a.push_mask(encode_mask(2, t(2), &[9; 3])),
            a.push_mask(encode_mask(1, t(3), &[1; 3])),
            a.push_mask(encode_mask(3, t(1), &[3; 3])),
            a.push_reading(&[0; 12]),
            a.push_reading(&encode_reading(1.0, &[1.0, 2.0])),
            a.push_reading(&encode_reading(f64::NAN, &[1.0])),
            a.push_reading(&encode_reading(1.0, &[f64::INFINITY])),
            a.push_reading(&encode_reading(-1.0, &[0.0])),
        ]
        .into_iter()
        .map(|o| o.refused.expect("refused").tag)
        .collect();
        assert_eq!(
            tags,
            [
                "mask_malformed",
                "mask_non_finite_time",
                "mask_frame_repeated",
                "mask_frame_repeated",
                "mask_time_backwards",
                "mask_time_backwards",
                "reading_malformed",
                "reading_joint_count",
                "reading_non_finite",
                "reading_non_finite",
                "reading_out_of_order",
            ]
        );
        assert_eq!(a, before);
    }

    #[test]
    fn the_state_resumes_identically() {
        let messages: Vec<(bool, Vec<u8>)> = (0..60).flat_map(|k| [(false, reading(k)), (true, mask(k))]).collect();
        let feed = |a: &mut Arrivals, msgs: &[(bool, Vec<u8>)]| -> Vec<Outcome> {
            msgs.iter().map(|(is_mask, m)| if *is_mask { a.push_mask(m.clone()) } else { a.push_reading(m) }).collect()
        };
        let mut whole = arrivals();
        let all = feed(&mut whole, &messages);
        let mut first = arrivals();
        let mut split = feed(&mut first, &messages[..45]);
        let mut resumed: Arrivals = serde_json::from_str(&serde_json::to_string(&first).unwrap()).unwrap();
        split.extend(feed(&mut resumed, &messages[45..]));
        assert_eq!(split, all);
        assert_eq!(resumed, whole);
    }

    #[test]
    fn a_mask_is_decoded_as_the_model_reads_it() {
        use vistr_data::{LabelMask, ObjectIds, encode_label_png};
        let labels = LabelMask::from_fn(2, 3, |r, c| [0, 1, 2][(r + c) % 3]);
        let ids: ObjectIds = "1,3".parse().unwrap();
        let ready = ReadyFrame {
            frame: 4,
            time_s: 0.1,
            message: Some(encode_mask(4, 0.1, &encode_label_png(&labels))),
            reported: Ok(vec![0.0]),
        };
        let binary =
            ModelInfo { robot: "r".into(), joints: vec!["a".into()], fps: FPS, height: 2, width: 3, object_ids: None };
        let labelled = ModelInfo { object_ids: Some(ids.clone()), ..binary.clone() };
        assert_eq!(ready.mask("c", &binary).unwrap(), labels.foreground(None));
        assert_eq!(ready.mask("c", &labelled).unwrap(), labels.foreground(Some(&ids)));
    }
}
