//! What a watched cell tells the plant as it goes: each frame's report, an alarm's start and
//! end, its status every few seconds and each message refused, as JSON objects
//! (docs/live.md has every field), handed to a [`Publish`] (the MQTT link; or nothing).

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::report::{ReportColumns, RowOrigin};
use vistr_detect::FrameReport;

/// Where a cell's outputs go: the broker, in `vistr watch`.
pub trait Publish: Send + Sync {
    /// Publishes `payload` on `<prefix>/<cell>/<level>`; returns `false` when it had to be
    /// dropped (the broker away for long).
    fn publish(&self, cell: &str, level: &str, payload: Vec<u8>, retain: bool) -> bool;

    /// Outputs dropped so far.
    fn dropped(&self) -> u64;
}

/// Columns whose values are text even when they look like numbers.
const TEXT_COLUMNS: [&str; 4] = ["cell", "run", "degraded_reason", "top_joint"];

/// A frame's report as a JSON object: the report CSV's columns, numbers as numbers (whole
/// ones as integers), empty fields as `null`.
#[must_use]
pub fn report_json(columns: &ReportColumns, origin: RowOrigin<'_>, report: &FrameReport) -> Vec<u8> {
    let mut record = Vec::new();
    columns.record(origin, report, &mut record);
    serde_json::to_vec(&row_json(&columns.header(), record)).expect("JSON of strings and numbers")
}

/// A report CSV row (its header and fields) as the JSON object [`report_json`] publishes.
#[must_use]
pub fn row_json(header: &[String], record: Vec<String>) -> Value {
    let mut object = Map::new();
    for (name, field) in header.iter().cloned().zip(record) {
        let value = if field.is_empty() {
            Value::Null
        } else if TEXT_COLUMNS.contains(&name.as_str()) {
            Value::String(field)
        } else if let Ok(integer) = field.parse::<i64>() {
            Value::Number(integer.into())
        } else {
            field.parse::<f64>().ok().and_then(serde_json::Number::from_f64).map_or(Value::String(field), Value::Number)
        };
        object.insert(name, value);
    }
    Value::Object(object)
}

/// An alarm's start or end.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AlarmMessage {
    /// `start` (the first frame in alarm) or `end` (the first frame after it not in alarm).
    pub event: &'static str,
    /// The cell.
    pub cell: String,
    /// The frame.
    pub frame: u64,
    /// Its capture time, seconds.
    pub time_s: f64,
    /// Its statistic (`null` when not tested).
    pub statistic: Option<f64>,
    /// The threshold in force.
    pub threshold: f64,
    /// The joint that contributed most (`null` when not tested).
    pub top_joint: Option<String>,
    /// At `end`: frames the alarm lasted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<u64>,
}

/// Follows a cell's alarm episodes, frame by frame; kept in the cell's checkpoint, so that
/// an alarm in progress at a restart is not announced twice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AlarmEpisodes {
    /// Frames of the current alarm, 0 when none.
    length: u64,
}

impl AlarmEpisodes {
    /// The message this frame gives, if it starts or ends an alarm. A degraded frame (never
    /// an alarm) does not end one: an alarm ends on a tested frame below the threshold.
    pub fn frame(&mut self, cell: &str, joints: &[String], report: &FrameReport, time_s: f64) -> Option<AlarmMessage> {
        let message = |event, frames| AlarmMessage {
            event,
            cell: cell.to_string(),
            frame: report.frame,
            time_s,
            statistic: report.statistic,
            threshold: report.threshold,
            top_joint: report.top_joint().map(|j| joints[j].clone()),
            frames,
        };
        if report.alarm {
            self.length += 1;
            (self.length == 1).then(|| message("start", None))
        } else if self.length > 0 && report.degraded.is_none() {
            let frames = std::mem::take(&mut self.length);
            Some(message("end", Some(frames)))
        } else {
            None
        }
    }

    /// Whether an alarm is on.
    #[must_use]
    pub fn in_alarm(&self) -> bool {
        self.length > 0
    }
}

/// A cell's health, every few seconds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StatusMessage {
    /// The cell.
    pub cell: String,
    /// Frames reported since the watch started (resumed counts included).
    pub frames: u64,
    /// Of those, degraded.
    pub degraded: u64,
    /// Of those, alarms.
    pub alarms: u64,
    /// Messages refused.
    pub refused: u64,
    /// Messages ignored as duplicates.
    pub duplicates: u64,
    /// Frames reported per second over the last interval.
    pub fps: f64,
    /// The longest time over the last interval from a frame's deciding message received to
    /// its report written, milliseconds (`null` with no frame).
    pub lag_ms: Option<f64>,
    /// Messages received and not yet processed.
    pub backlog: u64,
    /// The last frame reported.
    pub last_frame: Option<u64>,
    /// Whether an alarm is on.
    pub in_alarm: bool,
    /// No message came from the cell for longer than the stale limit.
    pub stale: bool,
    /// Outputs dropped because the broker was away.
    pub dropped_outputs: u64,
}

/// A message refused.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RefusedMessage<'a> {
    /// The cell (`null` for a message no cell takes).
    pub cell: Option<&'a str>,
    /// The topic it came on.
    pub topic: &'a str,
    /// The refusal's tag.
    pub tag: &'a str,
    /// Why.
    pub reason: &'a str,
}

/// Serialises an output message.
#[must_use]
pub fn to_json(message: &impl Serialize) -> Vec<u8> {
    serde_json::to_vec(message).expect("an output message serialises")
}
