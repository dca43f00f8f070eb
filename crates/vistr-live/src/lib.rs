//! Live detection beside running robot cells.
//!
//! | concept | module |
//! | --- | --- |
//! | following a run folder as a tracker writes it (`dir:RUN_DIR`) | [`follow`] |
#![forbid(unsafe_code)]

pub mod follow;

pub use follow::{DirCell, DirFeed, END_FILE, Event, FollowError, FollowSettings, MaskProblem, Position, RefusedLine};
