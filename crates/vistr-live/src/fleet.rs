//! A fleet worker on Kafka (feature `kafka`): detector workers in one consumer group share
//! the cells of a plant, and each cell's state moves with its partition.
//!
//! **Topics** (`<prefix>` is `vistr` by default; docs/fleet.md):
//!
//! | topic | key | value |
//! | --- | --- | --- |
//! | `<prefix>.input` | cell id | a mask or a reading message of [`crate::protocol`], header `vistr-kind` = `mask` or `encoder` |
//! | `<prefix>.reports`, `.alarms`, `.status`, `.refused` | cell id | the JSON of [`crate::outputs`] |
//! | `<prefix>.state` (compacted) | cell id | the cell's checkpoint |
//!
//! A cell's masks and readings share one topic so that, keyed by cell, they are in one
//! partition in one order: the order its [`Arrivals`] decides in, so that a worker taking the
//! partition over decides exactly as the last one did.
//!
//! **State moves with the partition.** Every [`FleetSettings::checkpoint_every`], and when
//! partitions are revoked or the worker stops, each cell with new messages has its state
//! (stream checkpoint, arrivals, counts, and the offset of its next message) produced to
//! the state topic; once those are acknowledged, the partition's offset is committed (a
//! commit refused during a rebalance only makes the next owner read more again). The
//! periodic round does not wait for the acknowledgements: it commits once they have come,
//! while the cells go on (a revocation and the stop do wait). A
//! worker given a partition reads the state topic for its cells and resumes them; a cell
//! skips the messages before its own saved offset. A worker that dies without revoking
//! loses nothing: its successor resumes from the last checkpoint and the committed offset,
//! and the frames after it are decided again with identical reports (at-least-once,
//! idempotent by cell and frame).
//!
//! A cell's model is `<models>/<cell>.vmodel`. A message with no key, no kind, or for a cell
//! without a model, and every message its arrivals refuse, is reported on the refused topic
//! and skipped: a poison message never stalls its partition.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use rdkafka::ClientContext;
use rdkafka::config::ClientConfig;
use rdkafka::consumer::{BaseConsumer, CommitMode, Consumer, ConsumerContext, Rebalance};
use rdkafka::error::KafkaError;
use rdkafka::message::{Headers, Message};
use rdkafka::producer::{
    BaseRecord, DefaultProducerContext, DeliveryResult, Producer, ProducerContext, ThreadedProducer,
};
use rdkafka::topic_partition_list::{Offset, TopicPartitionList};
use serde::{Deserialize, Serialize};
use vistr_data::{AngleUnit, model_file};
use vistr_detect::{Degradation, Detector, DetectorStream};

use crate::arrivals::{ArrivalSettings, Arrivals, ReadyFrame};
use crate::cell::{CellCounts, push_frame};
use crate::outputs::{AlarmEpisodes, RefusedMessage, StatusMessage, report_json, to_json};
use crate::pairing::PairingSettings;
use crate::protocol::Refusal;
use crate::report::{ReportColumns, RowOrigin};
use crate::watch::WatchLog;

/// The header naming an input message's kind.
pub const KIND_HEADER: &str = "vistr-kind";
/// The kind recorded in a cell's state record.
pub const FLEET_CELL_KIND: &str = "vistr-live/fleet-cell";
/// Its version (2: the alarm episode in progress).
pub const FLEET_CELL_VERSION: u32 = 2;
/// How often each cell's status is published.
const STATUS_EVERY: Duration = Duration::from_secs(2);
/// How long a produce or a commit may take before the worker gives up on it.
const KAFKA_WAIT: Duration = Duration::from_secs(10);

/// How a fleet worker runs.
#[derive(Clone, Debug)]
pub struct FleetSettings {
    /// The bootstrap servers, `host:port[,host:port...]`.
    pub brokers: String,
    /// The topics' prefix.
    pub prefix: String,
    /// The consumer group of the fleet's workers.
    pub group: String,
    /// The folder of the cells' models, `<cell>.vmodel` each.
    pub models: PathBuf,
    /// The unit of the readings' angles.
    pub angle_unit: AngleUnit,
    /// The pairing's largest skew; `None` for one frame period of each model.
    pub max_skew_s: Option<f64>,
    /// How often the cells with new messages are checkpointed and the offsets committed.
    pub checkpoint_every: Duration,
    /// After how long without a heartbeat the group gives a silent worker's partitions to
    /// the others.
    pub session_timeout: Duration,
}

impl FleetSettings {
    /// The defaults for a fleet on `brokers` with models in `models`.
    #[must_use]
    pub fn new(brokers: &str, models: PathBuf) -> Self {
        Self {
            brokers: brokers.to_string(),
            prefix: crate::protocol::DEFAULT_PREFIX.to_string(),
            group: "vistr-fleet".to_string(),
            models,
            angle_unit: AngleUnit::Deg,
            max_skew_s: None,
            checkpoint_every: Duration::from_secs(1),
            session_timeout: Duration::from_secs(10),
        }
    }
}

/// The fleet's topic names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FleetTopics {
    /// Masks and readings, keyed by cell.
    pub input: String,
    /// One JSON report per frame.
    pub reports: String,
    /// Alarm starts and ends.
    pub alarms: String,
    /// Each cell's status.
    pub status: String,
    /// Messages refused.
    pub refused: String,
    /// The cells' states (compacted).
    pub state: String,
}

impl FleetTopics {
    /// The topics under `prefix`.
    #[must_use]
    pub fn new(prefix: &str) -> Self {
        let name = |level: &str| format!("{prefix}.{level}");
        Self {
            input: name("input"),
            reports: name("reports"),
            alarms: name("alarms"),
            status: name("status"),
            refused: name("refused"),
            state: name("state"),
        }
    }
}

/// Why a worker cannot start or go on.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// Kafka refused something.
    #[error("Kafka ({brokers}): {what}: {source}")]
    Kafka {
        /// The bootstrap servers.
        brokers: String,
        /// What was being done.
        what: String,
        /// Why (boxed: it is large).
        #[source]
        source: Box<KafkaError>,
    },
    /// A cell's stream could not be checkpointed.
    #[error("cell {cell}: cannot checkpoint: {reason}")]
    Checkpoint {
        /// The cell.
        cell: String,
        /// Why.
        reason: String,
    },
    /// The models folder is not there.
    #[error("{}: no such models folder", path.display())]
    Models {
        /// The folder.
        path: PathBuf,
    },
}

/// What a cell's state record holds.
#[derive(Serialize, Deserialize)]
struct SavedCell {
    cell: String,
    partition: i32,
    /// The offset of the cell's next message in its partition.
    next_offset: i64,
    stream: Vec<u8>,
    arrivals: Arrivals,
    counts: CellCounts,
    /// The alarm in progress, if any: a cell resumed in its middle does not announce it again.
    episodes: AlarmEpisodes,
}

/// A version-1 state record (before episodes were kept), its layout frozen: resumed as not
/// in alarm.
#[derive(Deserialize)]
struct SavedCellV1 {
    cell: String,
    partition: i32,
    next_offset: i64,
    stream: Vec<u8>,
    arrivals: Arrivals,
    counts: CellCounts,
}

impl SavedCell {
    /// Decodes a state record of this version or the one before.
    fn from_bytes(origin: String, bytes: &[u8]) -> vistr_data::Result<Self> {
        model_file::from_bytes(&origin, bytes, FLEET_CELL_KIND, FLEET_CELL_VERSION).or_else(|error| {
            let v1 = model_file::from_bytes::<SavedCellV1>(&origin, bytes, FLEET_CELL_KIND, 1).map_err(|_| error)?;
            let SavedCellV1 { cell, partition, next_offset, stream, arrivals, counts } = v1;
            Ok(Self { cell, partition, next_offset, stream, arrivals, counts, episodes: AlarmEpisodes::default() })
        })
    }
}

/// A cell this worker runs.
struct FleetCell {
    stream: DetectorStream,
    arrivals: Arrivals,
    partition: i32,
    next_offset: i64,
    counts: CellCounts,
    columns: ReportColumns,
    episodes: AlarmEpisodes,
    /// Messages taken since the last checkpoint.
    dirty: bool,
    frames_at_status: u64,
    last_message: Instant,
}

/// What the worker did, for its summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FleetCounts {
    /// Frames reported.
    pub frames: u64,
    /// Messages refused.
    pub refused: u64,
    /// Cell checkpoints written.
    pub checkpoints: u64,
    /// Rebalances seen (assignments).
    pub assignments: u64,
}

/// The worker's state, shared with the rebalance callbacks (which run inside `poll`).
struct Core {
    settings: FleetSettings,
    topics: FleetTopics,
    /// The outputs' producer.
    producer: ThreadedProducer<DefaultProducerContext>,
    /// The states' own producer: a checkpoint waits for its states, not for the outputs.
    state_producer: ThreadedProducer<StateDeliveries>,
    /// The periodic round whose states are not all acknowledged yet.
    pending: Option<PendingRound>,
    /// Per partition, the offset last committed.
    committed: BTreeMap<i32, i64>,
    models: HashMap<String, Option<Arc<Detector>>>,
    cells: HashMap<String, FleetCell>,
    /// States read at assignment, for cells whose first message has not come yet.
    saved: HashMap<String, SavedCell>,
    assigned: BTreeSet<i32>,
    /// Per partition, the offset after the last message taken.
    taken: BTreeMap<i32, i64>,
    log: WatchLog,
    counts: FleetCounts,
    last_checkpoint: Instant,
    last_status: Instant,
    failure: Option<FleetError>,
}

struct FleetContext {
    core: Mutex<Core>,
}

/// The state producer's delivery reports: the cells whose states did not reach the brokers.
#[derive(Default)]
struct StateDeliveries {
    failed: Mutex<Vec<String>>,
}

impl ClientContext for StateDeliveries {}

impl ProducerContext for StateDeliveries {
    type DeliveryOpaque = ();

    fn delivery(&self, result: &DeliveryResult<'_>, (): ()) {
        if let Err((_, message)) = result {
            let cell = message.key().map(|k| String::from_utf8_lossy(k).into_owned()).unwrap_or_default();
            self.failed.lock().unwrap_or_else(PoisonError::into_inner).push(cell);
        }
    }
}

/// A checkpoint round whose states are produced, and not yet all acknowledged.
struct PendingRound {
    /// The cells whose states it carries.
    cells: Vec<String>,
    /// The offsets to commit once they are acknowledged: (partition, offset).
    offsets: Vec<(i32, i64)>,
}

impl ClientContext for FleetContext {}

impl ConsumerContext for FleetContext {
    fn pre_rebalance(&self, consumer: &BaseConsumer<Self>, rebalance: &Rebalance<'_>) {
        if let Rebalance::Revoke(list) = rebalance {
            let mut core = self.core.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let partitions: Vec<i32> = list.elements().iter().map(|e| e.partition()).collect();
            (core.log)(&format!("partitions {partitions:?} revoked: checkpointing their cells"));
            if let Err(e) = core.checkpoint(consumer, &partitions, CommitMode::Sync) {
                core.failure.get_or_insert(e);
            }
            core.release(&partitions);
        }
    }

    fn post_rebalance(&self, _consumer: &BaseConsumer<Self>, rebalance: &Rebalance<'_>) {
        if let Rebalance::Assign(list) = rebalance {
            let mut core = self.core.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let partitions: Vec<i32> = list.elements().iter().map(|e| e.partition()).collect();
            (core.log)(&format!("partitions {partitions:?} assigned"));
            core.counts.assignments += 1;
            if let Err(e) = core.assign(&partitions) {
                core.failure.get_or_insert(e);
            }
        }
    }
}

/// Runs one fleet worker until `stop` is set: joins the group, takes its partitions' cells,
/// reports their frames, checkpoints them, and at the end checkpoints everything and commits.
///
/// # Errors
/// Kafka refusing the worker's configuration, a checkpoint or a commit, or no models folder.
pub fn run_worker(settings: &FleetSettings, stop: &AtomicBool, log: WatchLog) -> Result<FleetCounts, FleetError> {
    if !settings.models.is_dir() {
        return Err(FleetError::Models { path: settings.models.clone() });
    }
    let kafka = |what: &str| {
        let brokers = settings.brokers.clone();
        let what = what.to_string();
        move |source| FleetError::Kafka { brokers, what, source: Box::new(source) }
    };
    let topics = FleetTopics::new(&settings.prefix);
    let config = || {
        let mut config = ClientConfig::new();
        config
            .set("bootstrap.servers", &settings.brokers)
            .set("linger.ms", "1")
            .set("message.max.bytes", "67108864")
            .set("enable.idempotence", "true");
        config
    };
    let now = Instant::now();
    let core = Core {
        settings: settings.clone(),
        topics: topics.clone(),
        producer: config().create().map_err(kafka("creating a producer"))?,
        state_producer: config()
            .create_with_context(StateDeliveries::default())
            .map_err(kafka("creating the state producer"))?,
        pending: None,
        models: HashMap::new(),
        cells: HashMap::new(),
        saved: HashMap::new(),
        assigned: BTreeSet::new(),
        taken: BTreeMap::new(),
        committed: BTreeMap::new(),
        log,
        counts: FleetCounts::default(),
        last_checkpoint: now,
        last_status: now,
        failure: None,
    };
    let context = FleetContext { core: Mutex::new(core) };
    let consumer: BaseConsumer<FleetContext> = ClientConfig::new()
        .set("bootstrap.servers", &settings.brokers)
        .set("group.id", &settings.group)
        .set("enable.auto.commit", "false")
        .set("auto.offset.reset", "earliest")
        .set("session.timeout.ms", settings.session_timeout.as_millis().to_string())
        .set("heartbeat.interval.ms", (settings.session_timeout.as_millis() / 5).max(100).to_string())
        .set("fetch.message.max.bytes", "67108864")
        // librdkafka's 500 ms default is harmless on a real broker, which answers a fetch as
        // soon as data is there; librdkafka's mock broker (tests, `cargo xtask bench`) holds
        // an empty fetch the whole time: 10 ms bounds that, at 100 empty fetches a second.
        .set("fetch.wait.max.ms", "10")
        .create_with_context(context)
        .map_err(kafka("creating the consumer"))?;
    consumer.subscribe(&[&topics.input]).map_err(kafka("subscribing"))?;
    while !stop.load(Ordering::SeqCst) {
        let message = consumer.poll(Duration::from_millis(100));
        let core = consumer.context();
        let mut core = core.core.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(failure) = core.failure.take() {
            return Err(failure);
        }
        match message {
            Some(Ok(message)) => {
                let kind = message
                    .headers()
                    .and_then(|h| h.iter().find(|h| h.key == KIND_HEADER).and_then(|h| h.value).map(<[u8]>::to_vec));
                let key = message.key().map(<[u8]>::to_vec);
                let payload = message.payload().unwrap_or_default().to_vec();
                let (partition, offset) = (message.partition(), message.offset());
                drop(message);
                core.take(partition, offset, key, kind, payload);
            }
            Some(Err(e)) => (core.log)(&format!("Kafka: {e}")),
            None => {}
        }
        core.settle(&consumer, CommitMode::Async)?;
        if core.last_checkpoint.elapsed() >= core.settings.checkpoint_every && core.pending.is_none() {
            let partitions: Vec<i32> = core.assigned.iter().copied().collect();
            core.checkpoint(&consumer, &partitions, CommitMode::Async)?;
        }
        if core.last_status.elapsed() >= STATUS_EVERY {
            core.publish_status();
        }
    }
    let counts = {
        let mut core = consumer.context().core.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let partitions: Vec<i32> = core.assigned.iter().copied().collect();
        core.checkpoint(&consumer, &partitions, CommitMode::Sync)?;
        core.publish_status();
        core.producer.flush(KAFKA_WAIT).map_err(kafka("flushing the outputs"))?;
        core.counts
    };
    // Leaving the group hands the partitions over at once (the revocation checkpoints
    // nothing new).
    consumer.unsubscribe();
    let _ = consumer.poll(Duration::from_millis(100));
    Ok(counts)
}

impl Core {
    fn kafka_error(&self, what: &str, source: KafkaError) -> FleetError {
        FleetError::Kafka { brokers: self.settings.brokers.clone(), what: what.to_string(), source: Box::new(source) }
    }

    /// Produces `payload` on `topic` keyed by `cell`, waiting up to a second for room in a
    /// full queue; `false` (and said) when it could not.
    fn send<C: ProducerContext<DeliveryOpaque = ()>>(
        &self,
        producer: &ThreadedProducer<C>,
        topic: &str,
        cell: &str,
        payload: &[u8],
    ) -> bool {
        let mut record = BaseRecord::to(topic).key(cell).payload(payload);
        for _ in 0..100 {
            match producer.send(record) {
                Ok(()) => return true,
                Err((KafkaError::MessageProduction(rdkafka::types::RDKafkaErrorCode::QueueFull), back)) => {
                    record = back;
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err((e, _)) => {
                    (self.log)(&format!("cannot produce on {topic}: {e}"));
                    return false;
                }
            }
        }
        (self.log)(&format!("dropped a message on {topic}: the producer's queue stayed full for a second"));
        false
    }

    /// Publishes an output (dropped, and said, when it cannot be).
    fn publish(&self, topic: &str, cell: &str, payload: &[u8]) {
        let _ = self.send(&self.producer, topic, cell, payload);
    }

    fn refuse(&mut self, cell: Option<&str>, refusal: &Refusal) {
        self.counts.refused += 1;
        (self.log)(&format!("cell {}: refused {refusal}", cell.unwrap_or("?")));
        let topic = self.topics.input.clone();
        let message = RefusedMessage { cell, topic: &topic, tag: refusal.tag, reason: &refusal.reason };
        self.publish(&self.topics.refused, cell.unwrap_or(""), &to_json(&message));
        if let Some(cell) = cell.and_then(|c| self.cells.get_mut(c)) {
            cell.counts.refused += 1;
        }
    }

    /// The detector of `cell`, loaded once; `None` when it has no model.
    fn detector(&mut self, cell: &str) -> Option<Arc<Detector>> {
        if let Some(known) = self.models.get(cell) {
            return known.clone();
        }
        let path = self.settings.models.join(format!("{cell}.vmodel"));
        let detector = match Detector::load(&path) {
            Ok(detector) => Some(Arc::new(detector)),
            Err(e) => {
                (self.log)(&format!("cell {cell}: no usable model at {}: {e}", path.display()));
                None
            }
        };
        self.models.insert(cell.to_string(), detector.clone());
        detector
    }

    /// The cell, started from its saved state or afresh.
    fn open_cell(&mut self, cell: &str, partition: i32) -> Result<(), Refusal> {
        if self.cells.contains_key(cell) {
            return Ok(());
        }
        if crate::protocol::check_cell_id(cell).is_err() {
            return Err(Refusal::new("unknown_cell", format!("`{cell}` is not a cell id")));
        }
        let Some(detector) = self.detector(cell) else {
            return Err(Refusal::new("unknown_cell", format!("no model {cell}.vmodel in the models folder")));
        };
        let info = detector.info();
        let columns = ReportColumns::of(&detector, true);
        let fresh = || -> Result<FleetCell, Refusal> {
            let pairing =
                PairingSettings { max_skew_s: self.settings.max_skew_s.unwrap_or(1.0 / info.fps), offset_s: 0.0 };
            let arrivals =
                Arrivals::new(info.joints.len(), self.settings.angle_unit, pairing, ArrivalSettings::default())
                    .map_err(|e| Refusal::new("unknown_cell", e.to_string()))?;
            Ok(FleetCell {
                stream: detector.stream(),
                arrivals,
                partition,
                next_offset: 0,
                counts: CellCounts::default(),
                columns: columns.clone(),
                episodes: AlarmEpisodes::default(),
                dirty: false,
                frames_at_status: 0,
                last_message: Instant::now(),
            })
        };
        let state = match self.saved.remove(cell).filter(|s| s.partition == partition) {
            Some(saved) => match DetectorStream::resume(&detector, &saved.stream) {
                Ok(stream) => FleetCell {
                    stream,
                    arrivals: saved.arrivals,
                    partition,
                    next_offset: saved.next_offset,
                    counts: saved.counts,
                    columns,
                    episodes: saved.episodes,
                    dirty: false,
                    frames_at_status: saved.counts.frames,
                    last_message: Instant::now(),
                },
                Err(e) => {
                    (self.log)(&format!("cell {cell}: its saved state does not fit its model ({e}): starting afresh"));
                    fresh()?
                }
            },
            None => fresh()?,
        };
        self.cells.insert(cell.to_string(), state);
        Ok(())
    }

    /// One input message.
    fn take(&mut self, partition: i32, offset: i64, key: Option<Vec<u8>>, kind: Option<Vec<u8>>, payload: Vec<u8>) {
        if !self.assigned.contains(&partition) {
            return;
        }
        self.taken.insert(partition, offset + 1);
        let Some(cell) = key.and_then(|k| String::from_utf8(k).ok()) else {
            return self.refuse(
                None,
                &Refusal::new("no_key", format!("partition {partition} offset {offset}: no cell id key")),
            );
        };
        if let Err(refusal) = self.open_cell(&cell, partition) {
            return self.refuse(Some(&cell), &refusal);
        }
        let entry = self.cells.get_mut(&cell).expect("opened");
        if offset < entry.next_offset {
            return; // already in the cell's saved state
        }
        entry.next_offset = offset + 1;
        entry.dirty = true;
        entry.last_message = Instant::now();
        let outcome = match kind.as_deref() {
            Some(b"mask") => entry.arrivals.push_mask(payload),
            Some(b"encoder") => entry.arrivals.push_reading(&payload),
            other => {
                let got = other.map_or("none".to_string(), |k| String::from_utf8_lossy(k).into_owned());
                let refusal =
                    Refusal::new("unknown_kind", format!("header {KIND_HEADER} is {got}, not mask or encoder"));
                return self.refuse(Some(&cell), &refusal);
            }
        };
        if outcome.duplicate {
            entry.counts.duplicates += 1;
        }
        if let Some(refusal) = &outcome.refused {
            self.refuse(Some(&cell), refusal);
        }
        for frame in outcome.frames {
            self.report(&cell, frame);
        }
    }

    /// One frame through its cell's stream, reported.
    fn report(&mut self, id: &str, ready: ReadyFrame) {
        let cell = self.cells.get_mut(id).expect("a cell's frame");
        let info = cell.stream.detector().info();
        let mask = ready.mask(id, info);
        let unreadable = match &mask {
            Err(Degradation::MaskUnreadable { reason }) if ready.message.is_some() => Some(reason.clone()),
            _ => None,
        };
        let report = push_frame(&mut cell.stream, mask, ready.reported, ready.time_s);
        cell.counts.frames += 1;
        cell.counts.degraded += u64::from(report.degraded.is_some());
        cell.counts.alarms += u64::from(report.alarm);
        let origin = RowOrigin { cell: Some(id), run: id, frame: ready.frame, time_s: ready.time_s };
        let json = report_json(&cell.columns, origin, &report);
        let joints = cell.stream.detector().info().joints.clone();
        let alarm = cell.episodes.frame(id, &joints, &report, ready.time_s);
        self.counts.frames += 1;
        self.publish(&self.topics.reports, id, &json);
        if let Some(alarm) = alarm {
            self.publish(&self.topics.alarms, id, &to_json(&alarm));
        }
        if let Some(reason) = unreadable {
            self.refuse(Some(id), &Refusal::new("mask_unreadable", reason));
        }
    }

    /// Checkpoints the cells of `partitions` that took messages since their last
    /// checkpoint, then commits those partitions once the state topic has the states.
    ///
    /// The periodic rounds (`CommitMode::Async`) do not wait: the round is left pending and
    /// [`Self::settle`] commits it asynchronously once every state is acknowledged (the
    /// commit only saves re-reading). A revocation and the stop (`CommitMode::Sync`) settle
    /// the round in flight, then wait for their own states and commit synchronously, so that
    /// the next owner re-reports nothing.
    fn checkpoint(
        &mut self,
        consumer: &BaseConsumer<FleetContext>,
        partitions: &[i32],
        mode: CommitMode,
    ) -> Result<(), FleetError> {
        self.last_checkpoint = Instant::now();
        let waits = matches!(mode, CommitMode::Sync);
        if waits {
            if let Err(e) = self.state_producer.flush(KAFKA_WAIT) {
                (self.log)(&format!("the last round's cell states not acknowledged ({e})"));
            }
            self.settle(consumer, CommitMode::Async)?;
        }
        let mut records = Vec::new();
        for (id, cell) in self.cells.iter().filter(|(_, c)| c.dirty && partitions.contains(&c.partition)) {
            let stream = cell
                .stream
                .checkpoint()
                .map_err(|e| FleetError::Checkpoint { cell: id.clone(), reason: e.to_string() })?;
            let saved = SavedCell {
                cell: id.clone(),
                partition: cell.partition,
                next_offset: cell.next_offset,
                stream,
                arrivals: cell.arrivals.clone(),
                counts: cell.counts,
                episodes: cell.episodes,
            };
            let bytes =
                model_file::to_bytes(FLEET_CELL_KIND, FLEET_CELL_VERSION, &saved).expect("a cell's state serialises");
            records.push((id.clone(), bytes));
        }
        let every = self.settings.checkpoint_every;
        if !records.iter().all(|(id, bytes)| self.send(&self.state_producer, &self.topics.state, id, bytes)) {
            // Brokers away: the states are kept (the cells stay dirty) and written at the
            // next round; the offsets are not committed past them meanwhile.
            (self.log)(&format!("cell states not produced: kept, and tried again in {every:?}"));
            return Ok(());
        }
        let cells: Vec<String> = records.into_iter().map(|(id, _)| id).collect();
        for id in &cells {
            if let Some(cell) = self.cells.get_mut(id) {
                cell.dirty = false;
            }
        }
        let offsets = partitions.iter().filter_map(|p| self.taken.get(p).map(|&offset| (*p, offset))).collect();
        self.pending = Some(PendingRound { cells, offsets });
        if waits {
            if let Err(e) = self.state_producer.flush(KAFKA_WAIT) {
                (self.log)(&format!("cell states not acknowledged ({e}): they will be written again"));
            }
            self.settle(consumer, CommitMode::Sync)?;
        }
        Ok(())
    }

    /// Settles the round in flight once every state it produced is acknowledged (or has
    /// failed): commits its offsets in `mode`, or, if a state failed, marks its cell for the
    /// next round and commits nothing.
    fn settle(&mut self, consumer: &BaseConsumer<FleetContext>, mode: CommitMode) -> Result<(), FleetError> {
        if self.pending.is_none() || self.state_producer.in_flight_count() > 0 {
            return Ok(());
        }
        let round = self.pending.take().expect("a round in flight");
        let failed =
            std::mem::take(&mut *self.state_producer.context().failed.lock().unwrap_or_else(PoisonError::into_inner));
        if !failed.is_empty() {
            for id in &failed {
                if let Some(cell) = self.cells.get_mut(id) {
                    cell.dirty = true;
                }
            }
            let every = self.settings.checkpoint_every;
            (self.log)(&format!(
                "{} of {} cell states not written (the first: {}): kept, and tried again in {every:?}",
                failed.len(),
                round.cells.len(),
                failed[0]
            ));
            return Ok(());
        }
        self.counts.checkpoints += round.cells.len() as u64;
        self.commit(consumer, &round.offsets, mode)
    }

    /// Commits `offsets` (partition, offset) that are not committed yet.
    fn commit(
        &mut self,
        consumer: &BaseConsumer<FleetContext>,
        offsets: &[(i32, i64)],
        mode: CommitMode,
    ) -> Result<(), FleetError> {
        let mut list = TopicPartitionList::new();
        for &(p, offset) in offsets {
            if self.assigned.contains(&p) && self.committed.get(&p) != Some(&offset) {
                list.add_partition_offset(&self.topics.input, p, Offset::Offset(offset))
                    .map_err(|e| self.kafka_error("listing offsets", e))?;
                self.committed.insert(p, offset);
            }
        }
        // The committed offset only says where the next owner starts reading: each cell's
        // state carries its own offset, and a cell skips what its state already holds. So a
        // commit the group refuses (a rebalance under way) costs a re-read, never a frame.
        if list.count() > 0
            && let Err(e) = consumer.commit(&list, mode)
        {
            (self.log)(&format!("offsets not committed ({e}): the partitions' next owner reads a little more again"));
            for element in list.elements() {
                self.committed.remove(&element.partition());
            }
        }
        Ok(())
    }

    /// Forgets the cells of revoked partitions.
    fn release(&mut self, partitions: &[i32]) {
        self.cells.retain(|_, c| !partitions.contains(&c.partition));
        self.saved.retain(|_, s| !partitions.contains(&s.partition));
        for p in partitions {
            self.assigned.remove(p);
            self.taken.remove(p);
            self.committed.remove(p);
        }
    }

    /// Takes new partitions: reads the state topic for their cells.
    fn assign(&mut self, partitions: &[i32]) -> Result<(), FleetError> {
        self.assigned.extend(partitions.iter().copied());
        let states = read_states(&self.settings.brokers, &self.topics.state)
            .map_err(|e| self.kafka_error("reading the state topic", e))?;
        let mut resumed = 0;
        for (cell, bytes) in states {
            let origin = format!("{}/{cell}", self.topics.state);
            match SavedCell::from_bytes(origin, &bytes) {
                Ok(saved) if partitions.contains(&saved.partition) && saved.cell == cell => {
                    self.saved.insert(cell, saved);
                    resumed += 1;
                }
                Ok(_) => {}
                Err(e) => (self.log)(&format!("cell {cell}: its state record is unreadable ({e}): ignored")),
            }
        }
        (self.log)(&format!("{resumed} cell state(s) to resume in partitions {partitions:?}"));
        Ok(())
    }

    fn publish_status(&mut self) {
        let elapsed = self.last_status.elapsed().as_secs_f64();
        self.last_status = Instant::now();
        let mut messages = Vec::new();
        for (id, cell) in &mut self.cells {
            let status = StatusMessage {
                cell: id.clone(),
                frames: cell.counts.frames,
                degraded: cell.counts.degraded,
                alarms: cell.counts.alarms,
                refused: cell.counts.refused,
                duplicates: cell.counts.duplicates,
                fps: (cell.counts.frames - cell.frames_at_status) as f64 / elapsed.max(1e-9),
                lag_ms: None,
                backlog: cell.arrivals.pending() as u64,
                last_frame: None,
                in_alarm: cell.episodes.in_alarm(),
                stale: cell.last_message.elapsed() >= Duration::from_secs(5),
                dropped_outputs: 0,
            };
            cell.frames_at_status = cell.counts.frames;
            messages.push((id.clone(), to_json(&status)));
        }
        for (id, json) in messages {
            self.publish(&self.topics.status, &id, &json);
        }
    }
}

/// The latest record of each key in the state topic.
fn read_states(brokers: &str, topic: &str) -> Result<HashMap<String, Vec<u8>>, KafkaError> {
    let reader: BaseConsumer = ClientConfig::new()
        .set("bootstrap.servers", brokers)
        .set("group.id", "vistr-state-reader")
        .set("enable.auto.commit", "false")
        .set("fetch.message.max.bytes", "67108864")
        .create()?;
    let metadata = reader.fetch_metadata(Some(topic), KAFKA_WAIT)?;
    let partitions: Vec<i32> = metadata
        .topics()
        .iter()
        .filter(|t| t.name() == topic)
        .flat_map(|t| t.partitions().iter().map(|p| p.id()))
        .collect();
    let mut list = TopicPartitionList::new();
    let mut ends = HashMap::new();
    for &p in &partitions {
        let (low, high) = reader.fetch_watermarks(topic, p, KAFKA_WAIT)?;
        if high > low {
            list.add_partition_offset(topic, p, Offset::Beginning)?;
            ends.insert(p, high);
        }
    }
    let mut states = HashMap::new();
    if ends.is_empty() {
        return Ok(states);
    }
    reader.assign(&list)?;
    let deadline = Instant::now() + KAFKA_WAIT;
    while !ends.is_empty() && Instant::now() < deadline {
        match reader.poll(Duration::from_millis(100)) {
            Some(Ok(message)) => {
                if let (Some(key), Some(value)) = (message.key(), message.payload()) {
                    states.insert(String::from_utf8_lossy(key).into_owned(), value.to_vec());
                }
                if ends.get(&message.partition()).is_some_and(|&end| message.offset() + 1 >= end) {
                    ends.remove(&message.partition());
                }
            }
            Some(Err(e)) => return Err(e),
            None => {}
        }
    }
    Ok(states)
}
