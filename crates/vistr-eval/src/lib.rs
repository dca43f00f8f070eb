//! How well a vistr detector does against what really happened: detection
//! metrics on ground truth, and the omniscient attacker's largest silent false
//! data.
//!
//! `metrics` tallies each frame's report of a run against `truth.csv`;
//! `stealth` searches the false data that adds no alarm. The crate turns on
//! `vistr-detect`'s `shared-estimates` feature, which an evaluation of many
//! methods on one dataset needs and a deployment does not.
#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod metrics;
pub mod stealth;

pub use metrics::{AttackSummary, CameraTally, FaultTally, RunTally, arl0_frames, attack_summaries, false_alarm_rate};
