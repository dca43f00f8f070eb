//! The MQTT protocol of `vistr watch`: topics, and the fixed byte layouts of the messages
//! a cell publishes to it. docs/live.md is the same contract for writers of clients.
//!
//! Every topic is `<prefix>/<cell>/<kind>` (prefix `vistr` by default):
//!
//! | kind | direction | payload |
//! | --- | --- | --- |
//! | `mask` | to vistr | frame (u64), capture time (f64, s, camera clock), then the mask's PNG file |
//! | `encoder` | to vistr | time (f64, s, controller clock), then one f64 per joint in the manifest's unit |
//! | `report`, `alarm`, `status`, `refused` | from vistr | JSON objects ([`crate::outputs`]) |
//!
//! Numbers are little-endian; f64 is IEEE 754 binary64. A cell id is one topic level: not
//! empty, without `/`, `+` or `#`, not starting with `_` (`<prefix>/_watch/...` is the
//! watch's own).
//!
//! ```
//! use vistr_live::protocol::{decode_mask, decode_reading, encode_mask, encode_reading};
//!
//! let message = encode_mask(7, 0.25, b"\x89PNG...");
//! let mask = decode_mask(&message).unwrap();
//! assert_eq!((mask.frame, mask.time_s, mask.png), (7, 0.25, &b"\x89PNG..."[..]));
//! let reading = encode_reading(0.25, &[90.0, -45.0]);
//! assert_eq!(decode_reading(&reading, 2).unwrap(), (0.25, vec![90.0, -45.0]));
//! ```

use std::fmt;

/// The topic prefix when none is configured.
pub const DEFAULT_PREFIX: &str = "vistr";
/// The topic level of the watch's own messages (no cell may have it as id).
pub const WATCH_LEVEL: &str = "_watch";
/// Bytes before a mask message's PNG.
pub const MASK_HEADER_BYTES: usize = 16;

/// What a message on a cell's topic carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum InputKind {
    /// A camera frame's mask (`<prefix>/<cell>/mask`).
    Mask,
    /// An encoder reading (`<prefix>/<cell>/encoder`).
    Reading,
}

/// The topics vistr publishes to, per cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// One message per frame: its report row.
    Report,
    /// An alarm's start and its end.
    Alarm,
    /// The cell's health, every few seconds (retained).
    Status,
    /// A message refused, with its reason.
    Refused,
}

impl OutputKind {
    /// The topic level.
    #[must_use]
    pub fn level(self) -> &'static str {
        match self {
            Self::Report => "report",
            Self::Alarm => "alarm",
            Self::Status => "status",
            Self::Refused => "refused",
        }
    }
}

/// `<prefix>/<cell>/<level>`.
#[must_use]
pub fn topic(prefix: &str, cell: &str, level: &str) -> String {
    format!("{prefix}/{cell}/{level}")
}

/// The cell and kind of an input topic, `None` for a topic of another shape or kind.
#[must_use]
pub fn parse_input_topic<'a>(prefix: &str, topic: &'a str) -> Option<(&'a str, InputKind)> {
    let rest = topic.strip_prefix(prefix)?.strip_prefix('/')?;
    let (cell, kind) = rest.split_once('/')?;
    let kind = match kind {
        "mask" => InputKind::Mask,
        "encoder" => InputKind::Reading,
        _ => return None,
    };
    Some((cell, kind))
}

/// Checks that `id` can be a cell's topic level.
///
/// # Errors
/// Why it cannot.
pub fn check_cell_id(id: &str) -> Result<(), String> {
    if id.is_empty() {
        return Err("a cell id must not be empty".into());
    }
    if id.contains(['/', '+', '#']) || id.chars().any(char::is_control) {
        return Err(format!("cell id `{id}` is one MQTT topic level: no `/`, `+`, `#` or control characters"));
    }
    if id.starts_with('_') {
        return Err(format!("cell id `{id}`: ids starting with `_` are the watch's own topics"));
    }
    Ok(())
}

/// A mask message, borrowed from its payload.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskMessage<'a> {
    /// The frame's number in its run (0, 1, 2, ...).
    pub frame: u64,
    /// Its capture time, seconds on the camera clock.
    pub time_s: f64,
    /// The mask's PNG file, as the dataset format stores it.
    pub png: &'a [u8],
}

/// Why a message was not used: its tag (for counts and the `refused` topic) and reason.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// A short machine-readable tag, such as `mask_malformed`.
    pub tag: &'static str,
    /// What was wrong, for a person.
    pub reason: String,
}

impl Refusal {
    /// A refusal with its tag and reason.
    pub fn new(tag: &'static str, reason: impl Into<String>) -> Self {
        Self { tag, reason: reason.into() }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.tag, self.reason)
    }
}

/// A mask message's payload.
#[must_use]
pub fn encode_mask(frame: u64, time_s: f64, png: &[u8]) -> Vec<u8> {
    let mut payload = Vec::with_capacity(MASK_HEADER_BYTES + png.len());
    payload.extend_from_slice(&frame.to_le_bytes());
    payload.extend_from_slice(&time_s.to_le_bytes());
    payload.extend_from_slice(png);
    payload
}

/// Reads a mask message's header; the PNG is decoded later, against the cell's mask size.
///
/// # Errors
/// `mask_malformed` for a payload shorter than its header, `mask_non_finite_time` for a
/// NaN or infinite time.
pub fn decode_mask(payload: &[u8]) -> Result<MaskMessage<'_>, Refusal> {
    if payload.len() < MASK_HEADER_BYTES {
        return Err(Refusal::new(
            "mask_malformed",
            format!(
                "{} bytes: a mask message has {MASK_HEADER_BYTES} bytes of frame and time, then a PNG",
                payload.len()
            ),
        ));
    }
    let frame = u64::from_le_bytes(payload[..8].try_into().expect("8 bytes"));
    let time_s = f64::from_le_bytes(payload[8..16].try_into().expect("8 bytes"));
    if !time_s.is_finite() {
        return Err(Refusal::new("mask_non_finite_time", format!("frame {frame}: capture time is {time_s}")));
    }
    Ok(MaskMessage { frame, time_s, png: &payload[MASK_HEADER_BYTES..] })
}

/// A reading message's payload: its time, then its angles.
#[must_use]
pub fn encode_reading(time_s: f64, angles: &[f64]) -> Vec<u8> {
    let mut payload = Vec::with_capacity(8 * (1 + angles.len()));
    payload.extend_from_slice(&time_s.to_le_bytes());
    for angle in angles {
        payload.extend_from_slice(&angle.to_le_bytes());
    }
    payload
}

/// Reads a reading message of a cell with `joints` joints: its time and angles, as sent
/// (finiteness is the pairing's to check).
///
/// # Errors
/// `reading_malformed` for a length that is not a whole number of f64s (or no angle),
/// `reading_joint_count` for another number of angles than joints.
pub fn decode_reading(payload: &[u8], joints: usize) -> Result<(f64, Vec<f64>), Refusal> {
    if !payload.len().is_multiple_of(8) || payload.len() < 16 {
        return Err(Refusal::new(
            "reading_malformed",
            format!("{} bytes: a reading is a time and one angle per joint, 8 bytes each", payload.len()),
        ));
    }
    let got = payload.len() / 8 - 1;
    if got != joints {
        return Err(Refusal::new("reading_joint_count", format!("{got} angles for {joints} joints")));
    }
    let mut values = payload.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")));
    let time_s = values.next().expect("a time");
    Ok((time_s, values.collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_their_layouts_are_fixed() {
        let payload = encode_mask(1, 0.5, &[0x89, b'P']);
        assert_eq!(payload, [1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xe0, 0x3f, 0x89, b'P']);
        let reading = encode_reading(2.0, &[-1.0]);
        assert_eq!(reading, [0, 0, 0, 0, 0, 0, 0, 0x40, 0, 0, 0, 0, 0, 0, 0xf0, 0xbf]);
        assert_eq!(decode_reading(&reading, 1), Ok((2.0, vec![-1.0])));
    }

    #[test]
    fn bad_payloads_are_refused_with_their_tag() {
        let tag = |r: Result<MaskMessage<'_>, Refusal>| r.unwrap_err().tag;
        assert_eq!(tag(decode_mask(&[0; 15])), "mask_malformed");
        assert_eq!(tag(decode_mask(&encode_mask(0, f64::NAN, &[]))), "mask_non_finite_time");
        let reading_tag = |p: &[u8], j| decode_reading(p, j).unwrap_err().tag;
        assert_eq!(reading_tag(&[0; 15], 1), "reading_malformed");
        assert_eq!(reading_tag(&[0; 8], 1), "reading_malformed");
        assert_eq!(reading_tag(&encode_reading(0.0, &[1.0, 2.0]), 6), "reading_joint_count");
    }

    #[test]
    fn topics_name_their_cell_and_kind() {
        assert_eq!(parse_input_topic("vistr", "vistr/press-3/mask"), Some(("press-3", InputKind::Mask)));
        assert_eq!(parse_input_topic("vistr", "vistr/a/encoder"), Some(("a", InputKind::Reading)));
        assert_eq!(parse_input_topic("vistr", "vistr/a/report"), None);
        assert_eq!(parse_input_topic("vistr", "vistrx/a/mask"), None);
        assert_eq!(topic("plant/vistr", "a", OutputKind::Alarm.level()), "plant/vistr/a/alarm");
        assert!(check_cell_id("press-3").is_ok());
        for bad in ["", "a/b", "a+", "#", "_watch"] {
            assert!(check_cell_id(bad).is_err(), "{bad}");
        }
    }
}
