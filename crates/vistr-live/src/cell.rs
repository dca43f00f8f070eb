//! One watched cell: its detector's stream fed from its feed, each frame's report written
//! as it is decided, and its state checkpointed so that a restart resumes it.
//!
//! **No frame is lost.** A frame's row is written (and flushed) before any checkpoint that
//! counts it, and a checkpoint is written to a temporary file renamed over the last one.
//! A process killed between the two re-reads the frames after its checkpoint when it
//! restarts and reports them again, with identical values: reports are at-least-once and
//! idempotent by (cell, frame). After a graceful stop the checkpoint is the last frame's, so
//! nothing is reported twice.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use vistr_data::{Mask, model_file};
use vistr_detect::{Degradation, Detector, DetectorStream, FrameInput, FrameReport};

use crate::config::{CellConfig, FeedSpec};
use crate::follow::{DirCell, DirFeed, Event, FollowSettings, Position};
use crate::report::{ReportColumns, ReportWriter, RowOrigin};

/// The kind recorded in a cell's checkpoint file.
pub const CELL_KIND: &str = "vistr-live/cell";
/// The cell checkpoint's version.
pub const CELL_VERSION: u32 = 1;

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
    position: Position,
    /// What was counted so far.
    counts: CellCounts,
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
    #[error("cell {cell}: feed {feed}")]
    Feed {
        /// The cell.
        cell: String,
        /// The feed.
        feed: String,
        /// Why (boxed: it can be large).
        #[source]
        source: Box<crate::follow::FollowError>,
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

/// A cell ready to run: its detector, stream, feed and where it checkpoints.
pub struct Cell {
    config: CellConfig,
    run: String,
    columns: ReportColumns,
    stream: DetectorStream,
    feed: DirFeed,
    counts: CellCounts,
    /// Frames between checkpoints: one second of frames at the model's rate.
    every: u64,
    since_checkpoint: u64,
}

impl Cell {
    /// Loads the cell's model, resumes its checkpoint if the file exists, and opens its feed
    /// there. `columns` are the report's (with a `cell` column).
    ///
    /// # Errors
    /// An unreadable model, a checkpoint of another cell, feed or model, or a feed that
    /// cannot be opened.
    pub fn start(config: &CellConfig, follow: FollowSettings) -> Result<Self, CellError> {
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
        let saved = if config.checkpoint.exists() {
            let state: CellState = model_file::load(&config.checkpoint, CELL_KIND, CELL_VERSION)
                .map_err(|e| checkpoint_error(e.to_string()))?;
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
            Some((stream, state.position, state.counts))
        } else {
            None
        };
        let FeedSpec::Dir(run_dir) = &config.feed;
        let dir_cell = DirCell {
            joints: info.joints.clone(),
            height: info.height,
            width: info.width,
            fps: info.fps,
            angle_unit: config.angle_unit,
        };
        let feed_error =
            |source| CellError::Feed { cell: cell.clone(), feed: feed_name.clone(), source: Box::new(source) };
        let (stream, feed, counts) = match saved {
            Some((stream, position, counts)) => {
                (stream, DirFeed::resume(run_dir, dir_cell, follow, &position).map_err(feed_error)?, counts)
            }
            None => (
                detector.stream(),
                DirFeed::open(run_dir, dir_cell, follow).map_err(feed_error)?,
                CellCounts::default(),
            ),
        };
        let run =
            run_dir.file_name().map_or_else(|| run_dir.display().to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Self {
            config: config.clone(),
            run,
            columns: ReportColumns::of(&detector, true),
            stream,
            feed,
            counts,
            every: info.fps.round().max(1.0) as u64,
            since_checkpoint: 0,
        })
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
    /// refused feed line. Returns whether the feed ended (rather than being stopped).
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
            let event = self.feed.next_event(Duration::from_millis(50)).map_err(|source| CellError::Feed {
                cell: self.config.id.clone(),
                feed: self.config.feed.to_string(),
                source: Box::new(source),
            })?;
            match event {
                None | Some(Event::Reading { .. }) => {}
                Some(Event::Refused(line)) => {
                    self.counts.refused += 1;
                    refused(&self.config.id, &line.to_string());
                }
                Some(Event::End) => break true,
                Some(Event::Frame { frame, time_s, mask, reported }) => {
                    let report = self.push(&mask, reported.as_deref(), time_s);
                    let origin = RowOrigin { cell: Some(&self.config.id), run: &self.run, frame, time_s };
                    let written = out.lock().unwrap_or_else(std::sync::PoisonError::into_inner).write(
                        &self.columns,
                        origin,
                        &report,
                    );
                    written.map_err(|source| CellError::Report { cell: self.config.id.clone(), source })?;
                    self.counts.frames += 1;
                    self.counts.degraded += u64::from(report.degraded.is_some());
                    self.counts.alarms += u64::from(report.alarm);
                    self.since_checkpoint += 1;
                    if self.since_checkpoint >= self.every {
                        self.checkpoint()?;
                    }
                }
            }
        };
        self.checkpoint()?;
        Ok(ended)
    }

    /// One frame through the stream: tested when its mask decoded and its reading is there.
    fn push(
        &mut self,
        mask: &Result<Mask, crate::follow::MaskProblem>,
        reported: Option<&[f64]>,
        time_s: f64,
    ) -> FrameReport {
        match (mask, reported) {
            (Ok(mask), Some(reported)) => self.stream.push(FrameInput { mask, reported, time_s }),
            (Ok(mask), None) => {
                self.stream.push_degraded(mask, time_s, Degradation::EncoderStale { before_s: None, after_s: None })
            }
            (Err(problem), _) => {
                let info = self.stream.detector().info();
                let (height, width) = (info.height, info.width);
                let reason = Degradation::MaskUnreadable { reason: problem.to_string() };
                self.stream.push_degraded(&Mask::new(height, width), time_s, reason)
            }
        }
    }

    /// Writes the cell's whole state to its checkpoint file (a temporary file, renamed).
    ///
    /// # Errors
    /// The state or the file not being written.
    pub fn checkpoint(&mut self) -> Result<(), CellError> {
        let path = &self.config.checkpoint;
        let error = |reason: String| CellError::Checkpoint { cell: self.config.id.clone(), path: path.clone(), reason };
        let stream = self.stream.checkpoint().map_err(|e| error(e.to_string()))?;
        let state = CellState {
            cell: self.config.id.clone(),
            feed: self.config.feed.to_string(),
            stream,
            position: self.feed.position(),
            counts: self.counts,
        };
        if let Some(folder) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(folder).map_err(|e| error(format!("cannot create {}: {e}", folder.display())))?;
        }
        let bytes = model_file::to_bytes(CELL_KIND, CELL_VERSION, &state).map_err(|e| error(e.to_string()))?;
        model_file::write_atomically(path, &bytes).map_err(|e| error(e.to_string()))?;
        self.since_checkpoint = 0;
        Ok(())
    }
}
