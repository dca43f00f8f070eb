#![doc = include_str!("../README.md")]
//!
//! # Modules
//!
//! | concept | module |
//! | --- | --- |
//! | one cell: stream, feed, report rows, checkpoints | [`cell`] |
//! | what `vistr watch` runs: cells, models, feeds, checkpoints | [`config`] |
//! | following a run folder as a tracker writes it (`dir:RUN_DIR`) | [`follow`] |
//! | pairing each mask with the reported angles at its capture time | [`pairing`] |
//! | one report row per frame, as `vistr detect` and `vistr watch` write it | [`report`] |
//! | every cell side by side into one report | [`mod@watch`] |
#![forbid(unsafe_code)]

pub mod cell;
pub mod config;
pub mod follow;
pub mod pairing;
pub mod report;
pub mod watch;

pub use cell::{CELL_KIND, CELL_VERSION, Cell, CellCounts, CellError};
pub use config::{CellConfig, ConfigError, FeedSpec, WatchConfig};
pub use follow::{DirCell, DirFeed, END_FILE, Event, FollowError, FollowSettings, MaskProblem, Position, RefusedLine};
pub use pairing::{Paired, Pairer, PairingError, PairingSettings, ReadingOutcome, ReadingRefusal};
pub use report::{ReportColumns, ReportWriter, RowOrigin};
pub use watch::{CellOutcome, WatchError, watch};
