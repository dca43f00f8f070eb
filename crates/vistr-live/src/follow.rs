//! The feed `dir:RUN_DIR`: following one run folder of the dataset format
//! while a tracker and a controller logger are still writing it.
//!
//! The folder has the layout of a run (`DATASET_FORMAT.md`): masks appear one
//! by one as `masks/NNNNNN.png` (the frame number zero-padded to 5 or more
//! digits, one width per run, learnt from the first mask found with a leading
//! zero), and rows are appended to `encoder.csv`, header first
//! (`frame,time_s,<joint names>`). Frame `k` is mask `k` and row `k`: a
//! [`Event::Frame`] carries the mask and the row's time and angles (converted
//! to radians from the cell's [`AngleUnit`]). A file named `END` in the folder
//! ends the stream.
//!
//! The writer owes the reader nothing, so [`DirFeed::next_event`] polls the
//! filesystem (every [`FollowSettings::poll`]; no inotify) and follows these
//! rules:
//!
//! - **Order.** Frames are delivered once each, in frame order. A frame waits
//!   for its mask to decode and for its encoder row, whichever comes last.
//! - **Half-written files.** A PNG that does not decode yet is retried (when
//!   its size or modification time changes) until it does. An `encoder.csv`
//!   line without its newline is left for the next poll.
//! - **Grace.** If frame `k`'s mask still does not decode (or is missing)
//!   [`FollowSettings::grace`] after the *next* frame became complete (mask
//!   decoded and row read), frame `k` is delivered degraded: its mask is a
//!   [`MaskProblem`] with the reason, and the feed moves on.
//! - **Late rows.** If frame `k`'s mask decodes but its row has not come
//!   [`FollowSettings::grace`] after the *next* frame's mask decoded, frame
//!   `k` is delivered with `reported: None` (the caller marks it
//!   encoder-stale; its time is extrapolated as at END): a logger that falls
//!   silent does not stall the frames. A row that comes after its frame was
//!   delivered is dropped.
//! - **END.** Once `END` exists, everything already written is final: a last
//!   line without a newline is read, frames whose masks do not decode are
//!   delivered degraded, a mask without a row is delivered with
//!   `reported: None` (the caller marks it encoder-stale; its time is then
//!   extrapolated at the cell's frame rate from the last row before it), rows
//!   past the last mask are delivered as [`Event::Reading`]s, and then
//!   [`Event::End`] (returned again on every later call).
//! - **Bad rows** are [`Event::Refused`] with the file, line and reason, in the
//!   words of the batch reader (`vistr_data::parse_angle_row`), and the feed
//!   goes on: a wrong field count, a non-numeric or non-finite cell, a `time_s`
//!   before the previous row's. The frame expected is then row-less. A frame
//!   number that skips ahead is refused and the count resumes after it (the
//!   frames skipped have no row); one that repeats an earlier frame is refused
//!   and skipped. A frame's row refused, or skipped, means the frame is
//!   delivered without angles as soon as its mask decodes.
//! - **Fatal errors** are [`FollowError`]s: a missing run folder at
//!   [`DirFeed::open`], a header that does not match the cell's joints, an
//!   `encoder.csv` that shrinks (the writer started over), an I/O failure.
//! - **Resuming.** [`DirFeed::position`] is what a checkpoint saves (serde);
//!   [`DirFeed::resume`] starts from it without decoding the masks of frames
//!   already delivered. [`Position::at_frame`] resumes from a frame number
//!   alone: `encoder.csv` is then read from the top and the rows before it
//!   skipped. A resumed feed may report again a refusal or a reading that lies
//!   after the saved byte offset.
//! - **Memory** holds only what is pending: the rows read ahead of their masks,
//!   refusals not yet returned, and at most two decoded masks.
//!
//! ```
//! use std::time::Duration;
//! use vistr_data::{AngleUnit, Mask, encode_mask_png};
//! use vistr_live::{DirCell, DirFeed, Event, FollowSettings};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = tempfile::tempdir()?;
//! std::fs::create_dir(run.path().join("masks"))?;
//! std::fs::write(run.path().join("masks/000000.png"), encode_mask_png(&Mask::new(2, 3)))?;
//! std::fs::write(run.path().join("encoder.csv"), "frame,time_s,s\n0,0.0,90\n")?;
//! std::fs::write(run.path().join("END"), "")?;
//!
//! let cell = DirCell {
//!     joints: vec!["s".into()],
//!     height: 2,
//!     width: 3,
//!     fps: 30.0,
//!     angle_unit: AngleUnit::Deg,
//!     object_ids: None,
//! };
//! let mut feed = DirFeed::open(run.path(), cell, FollowSettings::default())?;
//! match feed.next_event(Duration::from_secs(1))? {
//!     Some(Event::Frame { frame: 0, reported: Some(angles), .. }) => {
//!         assert!((angles[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12)
//!     }
//!     other => panic!("{other:?}"),
//! }
//! assert_eq!(feed.next_event(Duration::from_secs(1))?, Some(Event::End));
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use serde::{Deserialize, Serialize};
use vistr_data::{AngleRowError, AngleUnit, DataError, ENCODER_FILE, MASKS_DIR, Mask, ObjectIds};

/// The file whose appearance ends the stream.
pub const END_FILE: &str = "END";

/// The fewest digits a mask name has.
const MIN_DIGITS: usize = 5;
/// Widths probed for a mask name before the run's width is known.
const MAX_PROBED_DIGITS: usize = 9;

/// The facts of the cell the folder records, from the model.
#[derive(Debug, Clone, PartialEq)]
pub struct DirCell {
    /// Joint names, in the model's order: `encoder.csv`'s header must be
    /// `frame,time_s,` followed by these.
    pub joints: Vec<String>,
    /// Mask height in pixels.
    pub height: usize,
    /// Mask width in pixels.
    pub width: usize,
    /// Frames per second, used to time a frame that has no row.
    pub fps: f64,
    /// The unit of `encoder.csv`'s angles (the dataset manifest's `angle_unit`).
    pub angle_unit: AngleUnit,
    /// The mask labels that are the robot (the model's object ids), `None` for binary masks.
    pub object_ids: Option<ObjectIds>,
}

/// How the feed polls and how long it waits for a mask that does not decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FollowSettings {
    /// How often the folder is looked at while waiting.
    pub poll: Duration,
    /// How long a mask that does not decode is retried once the next frame is complete,
    /// and how long a frame waits for its row once the next frame's mask decodes.
    pub grace: Duration,
}

impl Default for FollowSettings {
    /// Poll every 10 ms, a grace of 1 s.
    fn default() -> Self {
        Self { poll: Duration::from_millis(10), grace: Duration::from_secs(1) }
    }
}

/// Why a frame's mask could not be delivered.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum MaskProblem {
    /// No mask file was found for the frame.
    Missing {
        /// The name looked for.
        path: PathBuf,
    },
    /// The mask file does not decode as a mask of the cell's size.
    Unreadable {
        /// The mask file.
        path: PathBuf,
        /// The decoder's message (naming the file).
        message: String,
    },
}

impl MaskProblem {
    /// A short machine-readable tag: `mask_missing` or `mask_unreadable`.
    pub fn tag(&self) -> &'static str {
        match self {
            Self::Missing { .. } => "mask_missing",
            Self::Unreadable { .. } => "mask_unreadable",
        }
    }
}

impl fmt::Display for MaskProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Missing { path } => write!(f, "{}: no mask for this frame", path.display()),
            Self::Unreadable { message, .. } => f.write_str(message),
        }
    }
}

/// An `encoder.csv` line the feed did not use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefusedLine {
    /// The file.
    pub path: PathBuf,
    /// 1-based line (the header is line 1).
    pub line: u64,
    /// What is wrong, with the column where one cell is at fault.
    pub reason: String,
}

impl fmt::Display for RefusedLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.path.display(), self.line, self.reason)
    }
}

/// What the feed delivers.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Event {
    /// Frame `frame`: its mask and its encoder row.
    Frame {
        /// The frame number.
        frame: u64,
        /// The row's `time_s`; without a row, extrapolated at the cell's frame
        /// rate from the last row before it (or `frame / fps`).
        time_s: f64,
        /// The decoded mask, or why there is none (a degraded frame).
        mask: Result<Mask, MaskProblem>,
        /// The row's angles in radians, in the cell's joint order; `None` when
        /// the row never came (END) or was refused (encoder-stale).
        reported: Option<Vec<f64>>,
    },
    /// A row past the last mask, read at END: a reading with no frame.
    Reading {
        /// The row's frame number.
        frame: u64,
        /// The row's `time_s`.
        time_s: f64,
        /// The row's angles in radians.
        reported: Vec<f64>,
    },
    /// An `encoder.csv` line that was not used.
    Refused(RefusedLine),
    /// `END` appeared and everything before it was delivered.
    End,
}

/// Where a feed is: what a checkpoint saves to resume it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Position {
    /// The next frame to deliver.
    pub next_frame: u64,
    /// Bytes of `encoder.csv` consumed: every row at or after `next_frame` starts at or after this offset.
    pub encoder_bytes: u64,
    /// Lines of `encoder.csv` before that offset (the header included).
    pub encoder_lines: u64,
    /// The frame number the next row should carry.
    pub next_row: u64,
    /// `time_s` of the last row accepted before the offset, if any.
    pub last_time_s: Option<f64>,
    /// The last row time known before `next_frame`, as (frame, time), to time row-less frames.
    pub time_anchor: Option<(u64, f64)>,
    /// Digits of the run's mask names, once known.
    pub mask_digits: Option<usize>,
}

impl Position {
    /// The start of a run.
    pub fn start() -> Self {
        Self::at_frame(0)
    }

    /// Resume at `frame` knowing nothing else: `encoder.csv` is read from the
    /// top and its rows before `frame` skipped.
    pub fn at_frame(frame: u64) -> Self {
        Self {
            next_frame: frame,
            encoder_bytes: 0,
            encoder_lines: 0,
            next_row: 0,
            last_time_s: None,
            time_anchor: None,
            mask_digits: None,
        }
    }
}

/// What stops a feed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FollowError {
    /// The run folder does not exist (or is not a folder).
    #[error("{}: no such run folder", path.display())]
    MissingFolder {
        /// The folder asked for.
        path: PathBuf,
    },
    /// The cell's facts or the settings cannot work.
    #[error("{message}")]
    Invalid {
        /// What is wrong.
        message: String,
    },
    /// `encoder.csv`'s header does not match the cell's joints.
    #[error(transparent)]
    Header(DataError),
    /// `encoder.csv` became shorter than what was already read: the writer started over.
    #[error("{}: shrank to {len} bytes after {consumed} were read: the writer started the file over", path.display())]
    Truncated {
        /// `encoder.csv`.
        path: PathBuf,
        /// Bytes already consumed.
        consumed: u64,
        /// Its length now.
        len: u64,
    },
    /// The operating system refused a read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
}

/// An accepted row waiting for its mask.
#[derive(Debug)]
struct PendingRow {
    frame: u64,
    time_s: f64,
    angles: Vec<f64>,
    /// The reader's state just before this row, for [`DirFeed::position`].
    before: ReaderState,
}

/// How far `encoder.csv` has been read, and what the next row must satisfy.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ReaderState {
    bytes: u64,
    lines: u64,
    next_row: u64,
    last_time_s: Option<f64>,
}

/// A mask file's length and modification time: when both are unchanged, so is its decoding.
type Stamp = (u64, Option<SystemTime>);

/// One decode attempt of a frame's mask, kept so an unchanged file is not decoded again.
#[derive(Debug)]
struct MaskSlot {
    frame: u64,
    /// Length and modification time of the file decoded; `None` when it was missing.
    stamp: Option<Stamp>,
    result: Result<Mask, MaskProblem>,
}

/// Follows one run folder as it is written; see the [module docs](self).
#[derive(Debug)]
pub struct DirFeed {
    run_dir: PathBuf,
    masks_dir: PathBuf,
    encoder_path: PathBuf,
    cell: DirCell,
    settings: FollowSettings,
    next_frame: u64,
    reader: ReaderState,
    mask_digits: Option<usize>,
    time_anchor: Option<(u64, f64)>,
    rows: VecDeque<PendingRow>,
    refused: VecDeque<RefusedLine>,
    slots: Vec<MaskSlot>,
    /// When the frame after `next_frame` was first seen complete while `next_frame`'s mask failed.
    grace_since: Option<Instant>,
    /// Set once `END` is seen: the highest mask frame present then.
    end: Option<Option<u64>>,
    ended: bool,
}

impl DirFeed {
    /// Starts following `run_dir` from its first frame.
    ///
    /// # Errors
    /// [`FollowError::MissingFolder`] if `run_dir` is not a folder,
    /// [`FollowError::Invalid`] for a cell without joints, an empty mask size,
    /// a frame rate that is not positive or a zero poll interval, and
    /// [`FollowError::Header`] if `encoder.csv` already has a header that does
    /// not match the joints.
    pub fn open(run_dir: &Path, cell: DirCell, settings: FollowSettings) -> Result<Self, FollowError> {
        Self::resume(run_dir, cell, settings, &Position::start())
    }

    /// Starts following `run_dir` from a saved [`Position`] (or
    /// [`Position::at_frame`]): the masks of earlier frames are not read.
    ///
    /// # Errors
    /// As [`DirFeed::open`], and [`FollowError::Truncated`] if `encoder.csv`
    /// is shorter than the position's offset.
    pub fn resume(
        run_dir: &Path,
        cell: DirCell,
        settings: FollowSettings,
        position: &Position,
    ) -> Result<Self, FollowError> {
        if !run_dir.is_dir() {
            return Err(FollowError::MissingFolder { path: run_dir.to_path_buf() });
        }
        let invalid = |message: String| Err(FollowError::Invalid { message });
        if cell.joints.is_empty() {
            return invalid("the cell has no joints".into());
        }
        if cell.height == 0 || cell.width == 0 {
            return invalid(format!(
                "the cell's masks are {} x {}: both sides must be positive",
                cell.height, cell.width
            ));
        }
        if !(cell.fps.is_finite() && cell.fps > 0.0) {
            return invalid(format!("the cell's frame rate is {}: it must be positive", cell.fps));
        }
        if settings.poll.is_zero() {
            return invalid("the poll interval is zero".into());
        }
        let mut feed = Self {
            masks_dir: run_dir.join(MASKS_DIR),
            encoder_path: run_dir.join(ENCODER_FILE),
            run_dir: run_dir.to_path_buf(),
            cell,
            settings,
            next_frame: position.next_frame,
            reader: ReaderState {
                bytes: position.encoder_bytes,
                lines: position.encoder_lines,
                next_row: position.next_row,
                last_time_s: position.last_time_s,
            },
            mask_digits: position.mask_digits,
            time_anchor: position.time_anchor,
            rows: VecDeque::new(),
            refused: VecDeque::new(),
            slots: Vec::new(),
            grace_since: None,
            end: None,
            ended: false,
        };
        // A header already there is checked now, so a wrong one fails at start.
        feed.read_encoder(false)?;
        Ok(feed)
    }

    /// The next event, polling the folder until one is ready or `wait` has
    /// passed (`Ok(None)`). After [`Event::End`], every call returns it again.
    ///
    /// # Errors
    /// A [`FollowError`] stops the feed: a header that does not match, an
    /// `encoder.csv` that shrank, an I/O failure.
    pub fn next_event(&mut self, wait: Duration) -> Result<Option<Event>, FollowError> {
        let deadline = Instant::now() + wait;
        loop {
            if let Some(event) = self.step()? {
                return Ok(Some(event));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep(self.settings.poll.min(deadline - now));
        }
    }

    /// Where the feed is, for a checkpoint: resuming from it delivers the
    /// frames from [`Position::next_frame`] on.
    pub fn position(&self) -> Position {
        let reader = self.rows.front().map_or(self.reader, |row| row.before);
        Position {
            next_frame: self.next_frame,
            encoder_bytes: reader.bytes,
            encoder_lines: reader.lines,
            next_row: reader.next_row,
            last_time_s: reader.last_time_s,
            time_anchor: self.time_anchor,
            mask_digits: self.mask_digits,
        }
    }

    /// The run folder followed.
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// One look at the folder: the event it makes ready, if any.
    fn step(&mut self) -> Result<Option<Event>, FollowError> {
        if self.ended {
            return Ok(Some(Event::End));
        }
        // END is looked at before the files, so what is read after it is final.
        if self.end.is_none() && self.run_dir.join(END_FILE).exists() {
            self.end = Some(self.last_mask_frame()?);
        }
        let at_end = self.end.is_some();
        self.read_encoder(at_end)?;
        if let Some(line) = self.refused.pop_front() {
            return Ok(Some(Event::Refused(line)));
        }
        let k = self.next_frame;
        if let Some(last_mask) = self.end
            && last_mask.is_none_or(|last| k > last)
        {
            // Past the last mask at END: the remaining rows are readings.
            return Ok(Some(match self.rows.pop_front() {
                Some(row) => Event::Reading { frame: row.frame, time_s: row.time_s, reported: row.angles },
                None => {
                    self.ended = true;
                    Event::End
                }
            }));
        }
        let row_known = self.row_settled(k);
        let mask_ok = self.try_mask(k)?.is_ok();
        if mask_ok {
            if row_known || at_end {
                return Ok(Some(self.deliver()));
            }
            // The row is late: wait, unless the camera has moved on (the next mask decodes)
            // for the grace period; a silent encoder logger must not stall the frames.
            if self.try_mask(k + 1)?.is_err() {
                self.grace_since = None;
                return Ok(None);
            }
            let since = *self.grace_since.get_or_insert_with(Instant::now);
            if since.elapsed() >= self.settings.grace {
                return Ok(Some(self.deliver()));
            }
            return Ok(None);
        }
        if at_end {
            return Ok(Some(self.deliver()));
        }
        // The mask does not decode: wait, unless the next frame is complete
        // and has been for the grace period.
        let next_complete = self.row_settled(k + 1) && self.try_mask(k + 1)?.is_ok();
        if !next_complete {
            self.grace_since = None;
            return Ok(None);
        }
        let since = *self.grace_since.get_or_insert_with(Instant::now);
        if since.elapsed() >= self.settings.grace {
            return Ok(Some(self.deliver()));
        }
        Ok(None)
    }

    /// Whether frame `k`'s row is read, or is known never to come (refused or skipped).
    fn row_settled(&self, k: u64) -> bool {
        self.reader.next_row > k
    }

    /// Delivers frame `next_frame` with its slot's mask (or problem) and its row, if any.
    fn deliver(&mut self) -> Event {
        let k = self.next_frame;
        let mask = match self.slots.iter().position(|slot| slot.frame == k) {
            Some(index) => self.slots.swap_remove(index).result,
            None => Err(MaskProblem::Missing { path: self.mask_path(k, self.mask_digits.unwrap_or(6)) }),
        };
        while self.rows.front().is_some_and(|row| row.frame < k) {
            self.rows.pop_front();
        }
        let (time_s, reported) = match self.rows.front() {
            Some(row) if row.frame == k => {
                let row = self.rows.pop_front().expect("the front row exists");
                self.time_anchor = Some((k, row.time_s));
                (row.time_s, Some(row.angles))
            }
            _ => {
                let time_s = match self.time_anchor {
                    Some((frame, time_s)) => time_s + (k - frame) as f64 / self.cell.fps,
                    None => k as f64 / self.cell.fps,
                };
                (time_s, None)
            }
        };
        self.next_frame += 1;
        self.grace_since = None;
        self.slots.retain(|slot| slot.frame > k);
        Event::Frame { frame: k, time_s, mask, reported }
    }

    /// The name of frame `k`'s mask at `digits` digits.
    fn mask_path(&self, k: u64, digits: usize) -> PathBuf {
        self.masks_dir.join(format!("{k:0digits$}.png"))
    }

    /// Decodes frame `k`'s mask unless the file is unchanged since the last
    /// attempt; returns the result kept in its slot.
    fn try_mask(&mut self, k: u64) -> Result<&Result<Mask, MaskProblem>, FollowError> {
        let index = match self.slots.iter().position(|slot| slot.frame == k) {
            Some(index) => index,
            None => {
                let path = self.mask_path(k, self.mask_digits.unwrap_or(6));
                self.slots.push(MaskSlot { frame: k, stamp: None, result: Err(MaskProblem::Missing { path }) });
                self.slots.len() - 1
            }
        };
        if self.slots[index].result.is_err() {
            let (stamp, result) = self.decode(k)?;
            let slot = &mut self.slots[index];
            slot.stamp = stamp;
            slot.result = result;
        }
        Ok(&self.slots[index].result)
    }

    /// Finds frame `k`'s mask file (learning the run's digit count) and
    /// decodes it if it exists and differs from the last attempt.
    fn decode(&mut self, k: u64) -> Result<(Option<Stamp>, Result<Mask, MaskProblem>), FollowError> {
        let natural = k.to_string().len();
        let widths: Vec<usize> = match self.mask_digits {
            Some(digits) => vec![digits],
            None => (MIN_DIGITS.max(natural)..=MAX_PROBED_DIGITS.max(natural)).collect(),
        };
        for digits in widths {
            let path = self.mask_path(k, digits);
            let metadata = match std::fs::metadata(&path) {
                Ok(metadata) => metadata,
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                Err(source) => return Err(FollowError::Io { path, source }),
            };
            if digits > natural {
                // A leading zero fixes the width of the run's names.
                self.mask_digits = Some(digits);
            }
            let stamp = Some((metadata.len(), metadata.modified().ok()));
            if let Some(slot) = self.slots.iter().find(|slot| slot.frame == k)
                && slot.stamp == stamp
            {
                return Ok((stamp, slot.result.clone()));
            }
            let bytes = match std::fs::read(&path) {
                Ok(bytes) => bytes,
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                Err(source) => return Err(FollowError::Io { path, source }),
            };
            let (height, width, ids) = (self.cell.height, self.cell.width, self.cell.object_ids.as_ref());
            let result = vistr_data::decode_mask_png_labels(&path, &bytes, height, width, ids)
                .map_err(|e| MaskProblem::Unreadable { message: e.to_string(), path: path.clone() });
            return Ok((stamp, result));
        }
        let path = self.mask_path(k, self.mask_digits.unwrap_or(6));
        Ok((None, Err(MaskProblem::Missing { path })))
    }

    /// The highest frame number among the mask files, if any.
    fn last_mask_frame(&self) -> Result<Option<u64>, FollowError> {
        let entries = match std::fs::read_dir(&self.masks_dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(FollowError::Io { path: self.masks_dir.clone(), source }),
        };
        let mut last = None;
        for entry in entries {
            let entry = entry.map_err(|source| FollowError::Io { path: self.masks_dir.clone(), source })?;
            let name = entry.file_name();
            let Some(digits) = name.to_str().and_then(|name| name.strip_suffix(".png")) else { continue };
            if digits.len() < MIN_DIGITS || !digits.bytes().all(|b| b.is_ascii_digit()) {
                continue;
            }
            if self.mask_digits.is_some_and(|width| digits.len() != width && digits.starts_with('0')) {
                continue;
            }
            if let Ok(frame) = digits.parse::<u64>() {
                last = last.max(Some(frame));
            }
        }
        Ok(last)
    }

    /// Reads the complete lines appended to `encoder.csv` since the last call
    /// (and, at END, a last line without its newline).
    fn read_encoder(&mut self, at_end: bool) -> Result<(), FollowError> {
        let path = self.encoder_path.clone();
        let io_error = |source| FollowError::Io { path: path.clone(), source };
        let mut file = match File::open(&self.encoder_path) {
            Ok(file) => file,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(io_error(e)),
        };
        let len = file.metadata().map_err(io_error)?.len();
        if len < self.reader.bytes {
            return Err(FollowError::Truncated { path: self.encoder_path.clone(), consumed: self.reader.bytes, len });
        }
        if len == self.reader.bytes {
            return Ok(());
        }
        file.seek(SeekFrom::Start(self.reader.bytes)).map_err(io_error)?;
        let mut input = BufReader::new(file);
        let mut line = Vec::new();
        loop {
            line.clear();
            let read = input.read_until(b'\n', &mut line).map_err(io_error)?;
            if read == 0 || (!line.ends_with(b"\n") && !at_end) {
                // A half-written line waits for its newline.
                return Ok(());
            }
            self.reader.bytes += read as u64;
            self.reader.lines += 1;
            self.take_line(&line)?;
        }
    }

    /// Handles one line of `encoder.csv` (with its newline, if any).
    fn take_line(&mut self, bytes: &[u8]) -> Result<(), FollowError> {
        let line = self.reader.lines;
        let before = ReaderState { bytes: self.reader.bytes - bytes.len() as u64, ..self.reader };
        let refuse = |reason: String| RefusedLine { path: self.encoder_path.clone(), line, reason };
        let Ok(text) = std::str::from_utf8(bytes) else {
            let refused = refuse("not UTF-8 text".into());
            if line == 1 {
                return Err(FollowError::Header(DataError::Csv {
                    path: refused.path,
                    line,
                    column: None,
                    message: refused.reason,
                }));
            }
            self.refused.push_back(refused);
            return Ok(());
        };
        let fields = match split_fields(text) {
            Ok(fields) => fields,
            Err(message) => {
                self.refused.push_back(refuse(message));
                return Ok(());
            }
        };
        let fields: Vec<&str> = fields.iter().map(String::as_str).collect();
        if line == 1 {
            return vistr_data::check_angle_header(&self.encoder_path, &fields, &self.cell.joints)
                .map_err(FollowError::Header);
        }
        if fields.is_empty() {
            // A blank line, as the batch reader skips it.
            return Ok(());
        }
        let expected = self.reader.next_row;
        let to_radians = self.cell.angle_unit.to_radians();
        match vistr_data::parse_angle_row(&self.encoder_path, line, &fields, &self.cell.joints, expected, to_radians) {
            Ok(row) => {
                self.reader.next_row += 1;
                if let Some(previous) = self.reader.last_time_s
                    && row.time_s < previous
                {
                    self.refused.push_back(refuse(format!(
                        "column `time_s`: {} s is before the previous row's {previous} s (time must not go backwards)",
                        row.time_s
                    )));
                    return Ok(());
                }
                self.reader.last_time_s = Some(row.time_s);
                if row.frame < self.next_frame {
                    // Delivered before a resume: only the time is kept, to time row-less frames.
                    self.time_anchor = Some((row.frame, row.time_s));
                    return Ok(());
                }
                self.rows.push_back(PendingRow { frame: row.frame, time_s: row.time_s, angles: row.angles, before });
            }
            Err(error) => {
                let frame = fields[0].parse::<u64>().ok();
                match &error {
                    // A frame ahead: the rows between are lost, the count resumes after it.
                    AngleRowError::Frame(_) if frame.is_some_and(|f| f > expected) => {
                        self.reader.next_row = frame.expect("checked") + 1;
                    }
                    AngleRowError::Frame(_) => {}
                    // The expected frame's row is bad: it is lost.
                    _ if frame == Some(expected) => self.reader.next_row += 1,
                    _ => {}
                }
                for error in error.into_errors() {
                    self.refused.push_back(refuse(csv_reason(error)));
                }
            }
        }
        Ok(())
    }
}

/// The message of a CSV error without its file and line (a [`RefusedLine`] names them).
fn csv_reason(error: DataError) -> String {
    match error {
        DataError::Csv { column: Some(column), message, .. } => format!("column `{column}`: {message}"),
        DataError::Csv { message, .. } => message,
        other => other.to_string(),
    }
}

/// Splits one CSV line into trimmed fields the way the batch reader does
/// (the `csv` crate, quotes allowed); a blank line has no fields.
fn split_fields(text: &str) -> Result<Vec<String>, String> {
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(text.as_bytes());
    match reader.records().next() {
        None => Ok(Vec::new()),
        Some(Ok(record)) => Ok(record.iter().map(str::to_string).collect()),
        Some(Err(e)) => Err(e.to_string()),
    }
}
