//! One watched cell: its detector's stream fed from its feed, each frame's report written
//! as it is decided, and its state checkpointed so that a restart resumes it.
//!
//! **No frame is lost.** A frame's row is written (and flushed) before any checkpoint that
//! counts it, and a checkpoint is written to a temporary file renamed over the last one.
//! A process killed between the two re-reads the frames after its checkpoint when it
//! restarts and reports them again, with identical values: reports are at-least-once and
//! idempotent by (cell, frame). After a graceful stop the checkpoint is the last frame's, so
//! nothing is reported twice.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use vistr_data::{Mask, model_file};
use vistr_detect::{Degradation, Detector, DetectorStream, FrameInput, FrameReport};

use crate::arrivals::{ArrivalSettings, Arrivals};
use crate::broker_feed::{BrokerEvent, BrokerFeed, BrokerLink, BrokerPosition};
use crate::config::{CellConfig, FeedSpec};
use crate::follow::{DirCell, DirFeed, Event, FollowSettings, Position};
use crate::outputs::{AlarmEpisodes, Publish, RefusedMessage, StatusMessage, report_json, to_json};
use crate::pairing::PairingSettings;
use crate::protocol::{InputKind, OutputKind};
use crate::report::{ReportColumns, ReportWriter, RowOrigin};

/// The kind recorded in a cell's checkpoint file.
pub const CELL_KIND: &str = "vistr-live/cell";
/// The cell checkpoint's version (2: broker feeds; 3: the alarm episode in progress).
pub const CELL_VERSION: u32 = 3;
/// How often a broker cell publishes its status.
pub const STATUS_EVERY: Duration = Duration::from_secs(2);
/// A broker cell from which no message came for this long is stale.
pub const STALE_AFTER: Duration = Duration::from_secs(5);

/// Where a cell's feed is.
#[derive(Serialize, Deserialize)]
enum FeedPosition {
    Dir(Position),
    Broker(BrokerPosition),
}

/// What a cell's checkpoint file holds.
#[derive(Serialize, Deserialize)]
struct CellState {
    /// The cell's id: a checkpoint of another cell is refused.
    cell: String,
    /// The feed it followed, as configured.
    feed: String,
    /// The stream's own checkpoint (bound to its model).
    stream: Vec<u8>,
    /// Where the feed is.
    position: FeedPosition,
    /// What was counted so far.
    counts: CellCounts,
    /// The alarm in progress, if any: a restart in its middle does not announce it again.
    episodes: AlarmEpisodes,
}

/// A version-2 checkpoint (before episodes were kept): resumed as not in alarm, so an
/// alarm in progress across the upgrade is announced once more.
#[derive(Deserialize)]
struct CellStateV2 {
    cell: String,
    feed: String,
    stream: Vec<u8>,
    position: FeedPosition,
    counts: CellCounts,
}

impl From<CellStateV2> for CellState {
    fn from(v2: CellStateV2) -> Self {
        let CellStateV2 { cell, feed, stream, position, counts } = v2;
        Self { cell, feed, stream, position, counts, episodes: AlarmEpisodes::default() }
    }
}

impl CellState {
    /// Reads a checkpoint file of this version or the one before (the file read once).
    fn load(path: &Path) -> vistr_data::Result<Self> {
        let bytes =
            std::fs::read(path).map_err(|source| vistr_data::DataError::Io { path: path.to_path_buf(), source })?;
        model_file::from_bytes(path, &bytes, CELL_KIND, CELL_VERSION).or_else(|error| {
            model_file::from_bytes::<CellStateV2>(path, &bytes, CELL_KIND, 2).map(Self::from).map_err(|_| error)
        })
    }
}

/// A cell's counts, for its status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CellCounts {
    /// Frames reported.
    pub frames: u64,
    /// Of those, degraded (not tested).
    pub degraded: u64,
    /// Of those, alarms.
    pub alarms: u64,
    /// Feed lines or messages refused.
    pub refused: u64,
    /// Messages ignored as duplicates (broker feeds).
    pub duplicates: u64,
}

/// Why a cell cannot start or go on.
#[derive(Debug, thiserror::Error)]
pub enum CellError {
    /// The model file cannot be used.
    #[error("cell {cell}: model {path}")]
    Model {
        /// The cell.
        cell: String,
        /// The model file.
        path: PathBuf,
        /// Why (boxed: a detector's error is large).
        #[source]
        source: Box<vistr_detect::DetectError>,
    },
    /// The checkpoint file cannot be used.
    #[error("cell {cell}: checkpoint {path}: {reason}")]
    Checkpoint {
        /// The cell.
        cell: String,
        /// The checkpoint file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The feed cannot be followed.
    #[error("cell {cell}: feed {feed}: {reason}")]
    Feed {
        /// The cell.
        cell: String,
        /// The feed.
        feed: String,
        /// Why.
        reason: String,
    },
    /// The report cannot be written.
    #[error("cell {cell}: writing its report")]
    Report {
        /// The cell.
        cell: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// A broker cell's link and where its outputs go.
pub struct BrokerAttachment {
    /// Its messages.
    pub link: BrokerLink,
    /// Its outputs' way to the broker.
    pub publisher: Arc<dyn Publish>,
}

/// A cell's journal folder: beside its checkpoint file.
#[must_use]
pub fn journal_dir(checkpoint: &Path) -> PathBuf {
    let mut name = checkpoint.as_os_str().to_owned();
    name.push(".journal");
    PathBuf::from(name)
}

enum Feed {
    Dir(Box<DirFeed>),
    Broker(Box<BrokerFeed>),
}

/// What a feed gave, in the cell's terms.
enum Arrived {
    Nothing,
    End,
    Refused {
        topic: Option<InputKind>,
        tag: &'static str,
        reason: String,
    },
    Duplicate,
    Frame {
        frame: u64,
        time_s: f64,
        mask: Result<Mask, Degradation>,
        reported: Result<Vec<f64>, Degradation>,
        received: Instant,
    },
}

/// A broker cell's outputs and status.
struct Announcer {
    publisher: Arc<dyn Publish>,
    episodes: AlarmEpisodes,
    last_status: Instant,
    frames_at_status: u64,
    lag_ms: Option<f64>,
    last_frame: Option<u64>,
    started: Instant,
}

/// A cell ready to run: its detector, stream, feed and where it checkpoints.
pub struct Cell {
    config: CellConfig,
    run: String,
    columns: ReportColumns,
    stream: DetectorStream,
    feed: Feed,
    announcer: Option<Announcer>,
    counts: CellCounts,
    /// Frames between checkpoints: one second of frames at the model's rate.
    every: u64,
    since_checkpoint: u64,
}

impl Cell {
    /// Loads the cell's model, resumes its checkpoint if the file exists, and opens its feed
    /// there. A broker cell needs its `broker` attachment (`vistr watch` starts the link
    /// first).
    ///
    /// # Errors
    /// An unreadable model, a checkpoint of another cell, feed or model, or a feed that
    /// cannot be opened.
    pub fn start(
        config: &CellConfig,
        follow: FollowSettings,
        broker: Option<BrokerAttachment>,
    ) -> Result<Self, CellError> {
        let cell = config.id.clone();
        let detector = Detector::load(&config.model).map_err(|source| CellError::Model {
            cell: cell.clone(),
            path: config.model.clone(),
            source: Box::new(source),
        })?;
        let info = detector.info().clone();
        let checkpoint_error =
            |reason: String| CellError::Checkpoint { cell: cell.clone(), path: config.checkpoint.clone(), reason };
        let feed_name = config.feed.to_string();
        let feed_error = |reason: String| CellError::Feed { cell: cell.clone(), feed: feed_name.clone(), reason };
        let saved = if config.checkpoint.exists() {
            let state = CellState::load(&config.checkpoint).map_err(|e| checkpoint_error(e.to_string()))?;
            if state.cell != config.id {
                return Err(checkpoint_error(format!("it is cell {}'s, not {}'s", state.cell, config.id)));
            }
            if state.feed != feed_name {
                return Err(checkpoint_error(format!(
                    "it follows {}, this cell's feed is {feed_name}: remove it to start the new feed from its first frame",
                    state.feed
                )));
            }
            let stream =
                DetectorStream::resume(&detector, &state.stream).map_err(|e| checkpoint_error(e.to_string()))?;
            Some((stream, state.position, state.counts, state.episodes))
        } else {
            None
        };
        let (stream, position, counts, episodes) = match saved {
            Some((stream, position, counts, episodes)) => (stream, Some(position), counts, episodes),
            None => (detector.stream(), None, CellCounts::default(), AlarmEpisodes::default()),
        };
        let (feed, run, announcer) = match (&config.feed, position) {
            (FeedSpec::Dir(run_dir), position) => {
                let dir_cell = DirCell {
                    joints: info.joints.clone(),
                    height: info.height,
                    width: info.width,
                    fps: info.fps,
                    angle_unit: config.angle_unit,
                    object_ids: info.object_ids.clone(),
                };
                let dir_error = |e: crate::follow::FollowError| feed_error(e.to_string());
                let feed = match position {
                    Some(FeedPosition::Dir(position)) => DirFeed::resume(run_dir, dir_cell, follow, &position),
                    Some(FeedPosition::Broker(_)) => return Err(checkpoint_error("it is a broker feed's".into())),
                    None => DirFeed::open(run_dir, dir_cell, follow),
                }
                .map_err(dir_error)?;
                let run = run_dir
                    .file_name()
                    .map_or_else(|| run_dir.display().to_string(), |n| n.to_string_lossy().into_owned());
                (Feed::Dir(Box::new(feed)), run, None)
            }
            (FeedSpec::Mqtt(_), position) => {
                let Some(attachment) = broker else {
                    return Err(feed_error("a broker cell needs its link to the broker".into()));
                };
                let position = match position {
                    Some(FeedPosition::Broker(position)) => position,
                    Some(FeedPosition::Dir(_)) => return Err(checkpoint_error("it is a folder feed's".into())),
                    None => {
                        let pairing =
                            PairingSettings { max_skew_s: config.max_skew_s.unwrap_or(1.0 / info.fps), offset_s: 0.0 };
                        let arrivals =
                            Arrivals::new(info.joints.len(), config.angle_unit, pairing, ArrivalSettings::default())
                                .map_err(|e| feed_error(e.to_string()))?;
                        BrokerPosition { journal: Default::default(), arrivals }
                    }
                };
                let journal = journal_dir(&config.checkpoint);
                let feed = BrokerFeed::new(&journal, position, attachment.link)
                    .map_err(|e| feed_error(format!("journal {}: {e}", journal.display())))?;
                let now = Instant::now();
                let announcer = Announcer {
                    publisher: attachment.publisher,
                    episodes,
                    last_status: now,
                    frames_at_status: counts.frames,
                    lag_ms: None,
                    last_frame: None,
                    started: now,
                };
                (Feed::Broker(Box::new(feed)), config.id.clone(), Some(announcer))
            }
        };
        Ok(Self {
            config: config.clone(),
            run,
            columns: ReportColumns::of(&detector, true),
            stream,
            feed,
            announcer,
            counts,
            every: info.fps.round().max(1.0) as u64,
            since_checkpoint: 0,
        })
    }

    /// Spreads the checkpoints of `count` cells over a second: cell `index` (0-based) makes
    /// its first checkpoint `index / count` of a second of frames early, so that cells fed
    /// in step do not all sync their files on the same frame (which delays every cell's
    /// next frames by the sum of those syncs).
    pub fn stagger_checkpoints(&mut self, index: usize, count: usize) {
        let count = count.max(1) as u64;
        self.since_checkpoint = self.every * (index as u64 % count) / count;
    }

    /// The cell's id.
    pub fn id(&self) -> &str {
        &self.config.id
    }

    /// Its counts so far (resumed ones included).
    pub fn counts(&self) -> CellCounts {
        self.counts
    }

    /// The report's columns.
    pub fn columns(&self) -> &ReportColumns {
        &self.columns
    }

    /// Runs until the feed ends or `stop()` says so, writing each frame's row to `out` and
    /// checkpointing every second of frames and at the end. `refused` hears of each
    /// refused feed line or message. Returns whether the feed ended (rather than being
    /// stopped). A broker feed never ends; at a stop, every message received is taken in
    /// and every frame received reported first.
    ///
    /// # Errors
    /// The feed failing, or the report or checkpoint not being written.
    pub fn run<W: std::io::Write>(
        &mut self,
        out: &Mutex<ReportWriter<W>>,
        stop: &(dyn Fn() -> bool + Sync),
        refused: &(dyn Fn(&str, &str) + Sync),
    ) -> Result<bool, CellError> {
        let ended = loop {
            if stop() {
                break false;
            }
            let arrived = self.next(Duration::from_millis(50))?;
            if matches!(arrived, Arrived::End) {
                break true;
            }
            self.take(arrived, out, refused)?;
            self.tick();
        };
        if let Feed::Broker(feed) = &mut self.feed {
            feed.flush();
        }
        while let Some(arrived) = self.decided() {
            self.take(arrived, out, refused)?;
        }
        self.checkpoint()?;
        self.tick();
        Ok(ended)
    }

    /// The feed's next event, waiting up to `wait`.
    fn next(&mut self, wait: Duration) -> Result<Arrived, CellError> {
        match &mut self.feed {
            Feed::Dir(feed) => {
                let event = feed.next_event(wait).map_err(|e| CellError::Feed {
                    cell: self.config.id.clone(),
                    feed: self.config.feed.to_string(),
                    reason: e.to_string(),
                })?;
                Ok(match event {
                    None | Some(Event::Reading { .. }) => Arrived::Nothing,
                    Some(Event::End) => Arrived::End,
                    Some(Event::Refused(line)) => {
                        Arrived::Refused { topic: None, tag: "encoder_line", reason: line.to_string() }
                    }
                    Some(Event::Frame { frame, time_s, mask, reported }) => Arrived::Frame {
                        frame,
                        time_s,
                        mask: mask.map_err(|problem| Degradation::MaskUnreadable { reason: problem.to_string() }),
                        reported: reported.ok_or(Degradation::EncoderStale { before_s: None, after_s: None }),
                        received: Instant::now(),
                    },
                })
            }
            Feed::Broker(feed) => Ok(feed.next_event(wait).map_or(Arrived::Nothing, |e| self.broker_event(e))),
        }
    }

    /// What was decided and not yet taken, without waiting (at a stop).
    fn decided(&mut self) -> Option<Arrived> {
        match &mut self.feed {
            Feed::Dir(_) => None,
            Feed::Broker(feed) => feed.decided().map(|e| self.broker_event(e)),
        }
    }

    fn broker_event(&self, event: BrokerEvent) -> Arrived {
        match event {
            BrokerEvent::Duplicate => Arrived::Duplicate,
            BrokerEvent::Refused { kind, refusal } => {
                Arrived::Refused { topic: Some(kind), tag: refusal.tag, reason: refusal.reason }
            }
            BrokerEvent::Frame(ready, received) => {
                let info = self.stream.detector().info();
                let mask = ready.mask(&self.config.id, info);
                Arrived::Frame { frame: ready.frame, time_s: ready.time_s, mask, reported: ready.reported, received }
            }
        }
    }

    /// Reports a frame, counts a refusal or a duplicate.
    fn take<W: std::io::Write>(
        &mut self,
        arrived: Arrived,
        out: &Mutex<ReportWriter<W>>,
        refused: &(dyn Fn(&str, &str) + Sync),
    ) -> Result<(), CellError> {
        match arrived {
            Arrived::Nothing | Arrived::End => {}
            Arrived::Duplicate => self.counts.duplicates += 1,
            Arrived::Refused { topic, tag, reason } => {
                self.counts.refused += 1;
                refused(&self.config.id, &format!("{tag}: {reason}"));
                if let Some(announcer) = &self.announcer {
                    let level = match topic {
                        Some(InputKind::Reading) => "encoder",
                        _ => "mask",
                    };
                    let topic = format!("{}/{level}", self.config.id);
                    let message = RefusedMessage { cell: Some(&self.config.id), topic: &topic, tag, reason: &reason };
                    announcer.publisher.publish(&self.config.id, OutputKind::Refused.level(), to_json(&message), false);
                }
            }
            Arrived::Frame { frame, time_s, mask, reported, received } => {
                if let (Err(Degradation::MaskUnreadable { reason }), Some(_)) = (&mask, &self.announcer) {
                    // A bad mask is a bad message too: said on the refused topic.
                    let reason = reason.clone();
                    self.take(
                        Arrived::Refused { topic: Some(InputKind::Mask), tag: "mask_unreadable", reason },
                        out,
                        refused,
                    )?;
                }
                let report = push_frame(&mut self.stream, mask, reported, time_s);
                let origin = RowOrigin { cell: Some(&self.config.id), run: &self.run, frame, time_s };
                let written =
                    out.lock().unwrap_or_else(std::sync::PoisonError::into_inner).write(&self.columns, origin, &report);
                written.map_err(|source| CellError::Report { cell: self.config.id.clone(), source })?;
                self.counts.frames += 1;
                self.counts.degraded += u64::from(report.degraded.is_some());
                self.counts.alarms += u64::from(report.alarm);
                if let Some(announcer) = &mut self.announcer {
                    let id = &self.config.id;
                    announcer.publisher.publish(
                        id,
                        OutputKind::Report.level(),
                        report_json(&self.columns, origin, &report),
                        false,
                    );
                    let joints = &self.stream.detector().info().joints;
                    if let Some(alarm) = announcer.episodes.frame(id, joints, &report, time_s) {
                        announcer.publisher.publish(id, OutputKind::Alarm.level(), to_json(&alarm), false);
                    }
                    let lag = received.elapsed().as_secs_f64() * 1e3;
                    announcer.lag_ms = Some(announcer.lag_ms.map_or(lag, |l| l.max(lag)));
                    announcer.last_frame = Some(frame);
                }
                self.since_checkpoint += 1;
                let settled = match &self.feed {
                    Feed::Dir(_) => true,
                    Feed::Broker(feed) => feed.settled(),
                };
                if self.since_checkpoint >= self.every && settled {
                    self.checkpoint()?;
                }
            }
        }
        Ok(())
    }

    /// Publishes the status of a broker cell when it is due.
    fn tick(&mut self) {
        let (Some(announcer), Feed::Broker(feed)) = (&mut self.announcer, &self.feed) else { return };
        let elapsed = announcer.last_status.elapsed();
        if elapsed < STATUS_EVERY {
            return;
        }
        let silent = feed.last_message().map_or(announcer.started.elapsed(), |t| t.elapsed());
        let status = StatusMessage {
            cell: self.config.id.clone(),
            frames: self.counts.frames,
            degraded: self.counts.degraded,
            alarms: self.counts.alarms,
            refused: self.counts.refused,
            duplicates: self.counts.duplicates,
            fps: (self.counts.frames - announcer.frames_at_status) as f64 / elapsed.as_secs_f64(),
            lag_ms: announcer.lag_ms.take(),
            backlog: feed.backlog(),
            last_frame: announcer.last_frame,
            in_alarm: announcer.episodes.in_alarm(),
            stale: silent >= STALE_AFTER,
            dropped_outputs: announcer.publisher.dropped(),
        };
        announcer.publisher.publish(&self.config.id, OutputKind::Status.level(), to_json(&status), true);
        announcer.last_status = Instant::now();
        announcer.frames_at_status = self.counts.frames;
    }

    /// Writes the cell's whole state to its checkpoint file (a temporary file, renamed),
    /// then lets the journal go up to it.
    ///
    /// # Errors
    /// The state or the file not being written.
    pub fn checkpoint(&mut self) -> Result<(), CellError> {
        let path = &self.config.checkpoint;
        let error = |reason: String| CellError::Checkpoint { cell: self.config.id.clone(), path: path.clone(), reason };
        let stream = self.stream.checkpoint().map_err(|e| error(e.to_string()))?;
        let position = match &self.feed {
            Feed::Dir(feed) => FeedPosition::Dir(feed.position()),
            Feed::Broker(feed) => FeedPosition::Broker(feed.position()),
        };
        let journal = match &position {
            FeedPosition::Broker(p) => Some(p.journal),
            FeedPosition::Dir(_) => None,
        };
        let state = CellState {
            cell: self.config.id.clone(),
            feed: self.config.feed.to_string(),
            stream,
            position,
            counts: self.counts,
            episodes: self.announcer.as_ref().map(|a| a.episodes).unwrap_or_default(),
        };
        if let Some(folder) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(folder).map_err(|e| error(format!("cannot create {}: {e}", folder.display())))?;
        }
        let bytes = model_file::to_bytes(CELL_KIND, CELL_VERSION, &state).map_err(|e| error(e.to_string()))?;
        model_file::write_atomically(path, &bytes).map_err(|e| error(e.to_string()))?;
        if let (Feed::Broker(feed), Some(journal)) = (&self.feed, journal) {
            feed.release(journal).map_err(|e| error(format!("cannot release its journal: {e}")))?;
        }
        self.since_checkpoint = 0;
        Ok(())
    }
}

/// One frame through `stream`: tested when its mask decoded and its reading is there, else
/// pushed degraded (an empty mask standing for one that never came or does not decode).
pub(crate) fn push_frame(
    stream: &mut DetectorStream,
    mask: Result<Mask, Degradation>,
    reported: Result<Vec<f64>, Degradation>,
    time_s: f64,
) -> FrameReport {
    match (mask, reported) {
        (Ok(mask), Ok(reported)) => stream.push(FrameInput { mask: &mask, reported: &reported, time_s }),
        (Ok(mask), Err(why)) => stream.push_degraded(&mask, time_s, why),
        (Err(why), _) => {
            let info = stream.detector().info();
            let blank = Mask::new(info.height, info.width);
            stream.push_degraded(&blank, time_s, why)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alarm_report() -> FrameReport {
        FrameReport {
            frame: 7,
            cycle: 0,
            phase: 7,
            estimate: None,
            residual: None,
            predictive_mean: None,
            omega: None,
            predictive_sd: None,
            statistic: Some(40.0),
            threshold: 20.0,
            alarm: true,
            image_statistic: None,
            image_threshold: None,
            contributions: None,
            degraded: None,
            camera_shift: (0, 0),
            vision_lost: false,
        }
    }

    fn counts() -> CellCounts {
        CellCounts { frames: 90, degraded: 1, alarms: 12, refused: 0, duplicates: 3 }
    }

    #[test]
    fn a_checkpoint_keeps_the_alarm_in_progress() {
        let folder = tempfile::tempdir().unwrap();
        let path = folder.path().join("cell.ckpt");
        let mut episodes = AlarmEpisodes::default();
        let state = CellState {
            cell: "press-3".into(),
            feed: "dir:/runs/r".into(),
            stream: vec![1, 2, 3],
            position: FeedPosition::Dir(Position::at_frame(90)),
            counts: counts(),
            episodes,
        };
        model_file::save(&path, CELL_KIND, CELL_VERSION, &state).unwrap();
        assert_eq!(CellState::load(&path).unwrap().episodes, episodes);
        // In alarm: a frame past the threshold.
        let report = alarm_report();
        assert!(episodes.frame("press-3", &[], &report, 3.0).is_some_and(|m| m.event == "start"));
        let state = CellState { episodes, ..state };
        model_file::save(&path, CELL_KIND, CELL_VERSION, &state).unwrap();
        let mut resumed = CellState::load(&path).unwrap().episodes;
        assert!(resumed.in_alarm());
        assert_eq!(resumed.frame("press-3", &[], &report, 3.1), None, "the alarm goes on, not announced again");
    }

    #[test]
    fn a_version_2_checkpoint_resumes_out_of_alarm() {
        let folder = tempfile::tempdir().unwrap();
        let path = folder.path().join("cell.ckpt");
        // Version 2's fields, in order (bincode writes a struct as its fields).
        let v2 = ("press-3", "dir:/runs/r", vec![1u8, 2, 3], FeedPosition::Dir(Position::at_frame(90)), counts());
        model_file::save(&path, CELL_KIND, 2, &v2).unwrap();
        let state = CellState::load(&path).unwrap();
        assert_eq!((state.cell.as_str(), state.stream, state.counts), ("press-3", vec![1, 2, 3], counts()));
        assert!(!state.episodes.in_alarm());
        // Any other version is refused, naming it.
        model_file::save(&path, CELL_KIND, 1, &v2).unwrap();
        let error = CellState::load(&path).err().unwrap().to_string();
        assert!(error.contains("version"), "{error}");
    }
}
