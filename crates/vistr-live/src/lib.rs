#![doc = include_str!("../README.md")]
//!
//! # Modules
//!
//! | concept | module |
//! | --- | --- |
//! | a cell's MQTT messages put in frame order and paired | [`arrivals`] |
//! | a cell's feed from a broker: its journal replayed, then the link's messages | [`broker_feed`] |
//! | every message received, kept until a checkpoint covers it | [`journal`] |
//! | the link to an MQTT broker (feature `mqtt`) | `mqtt` |
//! | its user name and password, and TLS for `mqtts://` (feature `mqtt`) | `mqtt_tls` |
//! | reports, alarms, status and refusals, as JSON for the plant | [`outputs`] |
//! | one cell: stream, feed, report rows, checkpoints | [`cell`] |
//! | what `vistr watch` runs: cells, models, feeds, checkpoints | [`config`] |
//! | a fleet worker on Kafka: cells shared by a consumer group, state moving with partitions (feature `kafka`) | `fleet` |
//! | following a run folder as a tracker writes it (`dir:RUN_DIR`) | [`follow`] |
//! | pairing each mask with the reported angles at its capture time | [`pairing`] |
//! | the MQTT topics and byte layouts | [`protocol`] |
//! | one report row per frame, as `vistr detect` and `vistr watch` write it | [`report`] |
//! | every cell side by side into one report | [`mod@watch`] |
#![forbid(unsafe_code)]

pub mod arrivals;
pub mod broker_feed;
pub mod cell;
pub mod config;
#[cfg(feature = "kafka")]
pub mod fleet;
pub mod follow;
pub mod journal;
#[cfg(feature = "mqtt")]
pub mod mqtt;
#[cfg(feature = "mqtt")]
pub mod mqtt_tls;
pub mod outputs;
pub mod pairing;
pub mod protocol;
pub mod report;
pub mod watch;

pub use cell::{CELL_KIND, CELL_VERSION, Cell, CellCounts, CellError};
pub use config::{BrokerSpec, CellConfig, ConfigError, FeedSpec, MqttSecurity, WatchConfig};
pub use follow::{DirCell, DirFeed, END_FILE, Event, FollowError, FollowSettings, MaskProblem, Position, RefusedLine};
pub use pairing::{Paired, Pairer, PairingError, PairingSettings, ReadingOutcome, ReadingRefusal};
pub use report::{ReportColumns, ReportWriter, RowOrigin};
pub use watch::{CellOutcome, WatchError, WatchLog, watch};
