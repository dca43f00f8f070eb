//! Live detection beside running robot cells.
//!
//! | concept | module |
//! | --- | --- |
//! | what `vistr watch` runs: cells, models, feeds, checkpoints | [`config`] |
//! | one report row per frame, as `vistr detect` and `vistr watch` write it | [`report`] |
#![forbid(unsafe_code)]

pub mod config;
pub mod report;

pub use config::{CellConfig, ConfigError, FeedSpec, WatchConfig};
pub use report::{ReportColumns, ReportWriter, RowOrigin};
