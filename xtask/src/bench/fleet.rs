//! The fleet figures of `cargo xtask bench` (with the live ones, [`super::live`]): how long a
//! fleet of two workers on Kafka takes from a camera's mask to its report, and how many cells
//! at 30 fps it carries on two cores (docs/fleet.md).
//!
//! **Method.** The live bench's fit and frames ([`super::live`]: vistr's default detector on
//! the paper preset's fit runs, the first 12 s of a nominal holdout run at 480 x 640), each
//! cell's model a hard link to the one fitted model in a models folder of the measurement's
//! own (`cell-000.vmodel`, ...).
//!
//! Each measurement with `N` cells starts its own librdkafka mock cluster (3 brokers, in this
//! process, over loopback sockets; `rdkafka::mocking`) with the fleet's topics created as
//! the fleet test does: `vistr.input`, `vistr.reports` and `vistr.state` with 4 partitions,
//! the others with 1. Two workers ([`vistr_live::fleet::run_worker`], `FleetSettings::new`
//! with the workload's angle unit, one consumer group) run in two threads of this process,
//! each with its own stop flag; the frames start once both have logged their assignment and
//! the 4 partitions are split between them.
//!
//! One publisher thread (one producer, `linger.ms` 0) paces the frames by the wall clock
//! exactly as the live bench does: cell `c`'s frame `k` at `start + (k + c / N) / 30 s`, its
//! reading then its mask on `vistr.input`, keyed by cell, with their `vistr-kind` header. A
//! listener (one consumer assigned every partition of `vistr.reports` from the beginning)
//! timestamps each report as it polls it. A frame's latency is from just before its mask's
//! produce call to its report's consumption: both clients' queues, the mock brokers, the
//! worker's fetch, pairing, decode, detector, report JSON and produce, all included.
//!
//! The mock broker holds a fetch that finds no data for the consumer's whole
//! `fetch.wait.max.ms`, without cutting it short when data is produced meanwhile (a real
//! broker answers as soon as `fetch.min.bytes` are there; librdkafka's
//! `rdkafka_mock_handlers.c`, "If there was no data, delay up to MaxWait"). The listener's
//! `fetch.wait.max.ms` is therefore 1 ms, so that the instrument adds at most about that; the
//! workers' is fleet.rs's own (10 ms; at librdkafka's default, 500 ms, the reports came in
//! bursts every half second: p50 274 ms, p99 542 ms at 32 cells).
//!
//! The sustained test and the ladder are the live bench's ([`super::live`], "Figures"):
//! every frame's report heard once and every frame counted by the workers with no refusal, no
//! growing backlog between the window's first and last quarters, a p99 under 250 ms in the
//! last, the publisher on schedule. The first 2 s of frames are a warm-up and not counted.
//!
//! Everything runs in this process on the same 2 cores: the mock cluster (one thread,
//! `rdk:mock`, for all its brokers, and its client's threads), the two workers (their loops,
//! threads `fleet-worker-*`, and the threads of their Kafka clients), and the bench's
//! publisher and listener with their clients. Each measurement prints where the CPU went, by
//! those groups (from `/proc/self/task`, each thread assigned to the client whose creation
//! made it appear).
//!
//! **Figures** (kept as measured): `fleet/latency_p50_ms/cells_32`,
//! `fleet/latency_p99_ms/cells_32`, `fleet/max_cells_30fps` (32, then the live bench's
//! [`super::live::LADDER`] until the first count not sustained).

use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail, ensure};
use rdkafka::config::ClientConfig;
use rdkafka::consumer::{BaseConsumer, Consumer};
use rdkafka::error::KafkaError;
use rdkafka::message::{Header, Message, OwnedHeaders};
use rdkafka::mocking::MockCluster;
use rdkafka::producer::{BaseRecord, DefaultProducerContext, ThreadedProducer};
use rdkafka::topic_partition_list::{Offset, TopicPartitionList};
use rdkafka::types::RDKafkaErrorCode;
use vistr_live::WatchLog;
use vistr_live::fleet::{FleetCounts, FleetSettings, FleetTopics, KIND_HEADER, run_worker};

use super::Figure;
use super::live::{
    DRAIN, FPS, FrameMessages, NOISY_NEIGHBOURS, START_WAIT, Summary, Workload, climb, cpu_seconds, dump, heard_notes,
    machine_cpu,
};

/// The prefix of the fleet figures.
pub const PREFIX: &str = super::FLEET_PREFIX;
/// The workers of the fleet.
const WORKERS: usize = 2;
/// The partitions of the input, reports and state topics.
const PARTITIONS: i32 = 4;
/// The mock cluster's brokers.
const BROKERS: i32 = 3;
/// The cell count whose latencies are figures.
const LATENCY_CELLS: usize = 32;
/// How long the workers may take to join the group and split the partitions.
const JOIN_WAIT: Duration = Duration::from_secs(60);

/// Measures the fleet figures (see the module docs) in `work` with `load`'s model and frames.
///
/// # Errors
/// A mock cluster, client or worker that does not start, a worker that fails.
pub(super) fn figures(work: &Path, load: &Workload) -> Result<Vec<Figure>> {
    let mut figures = Vec::new();
    let summary = Session::run(load, LATENCY_CELLS, work)?.summary();
    summary.print("fleet", LATENCY_CELLS);
    figures.push(Figure::as_measured(format!("{PREFIX}latency_p50_ms/cells_{LATENCY_CELLS}"), summary.p50_ms, "ms"));
    figures.push(Figure::as_measured(format!("{PREFIX}latency_p99_ms/cells_{LATENCY_CELLS}"), summary.p99_ms, "ms"));
    let mut sustained = 0;
    if summary.sustained() {
        sustained = climb("fleet", LATENCY_CELLS, |cells| Ok(Session::run(load, cells, work)?.summary()))?;
    }
    figures.push(Figure::as_measured(format!("{PREFIX}max_cells_30fps"), sustained as f64, "cells"));
    Ok(figures)
}

/// The ids of this process's threads.
fn threads() -> BTreeSet<String> {
    std::fs::read_dir("/proc/self/task")
        .map(|dir| dir.flatten().map(|t| t.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default()
}

/// The parts of the process whose CPU is told apart.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
enum Part {
    /// The mock cluster's own thread (`rdk:mock`, every broker).
    Mock,
    /// The threads of the mock cluster's client.
    MockClient,
    /// The workers' loops (`fleet-worker-*`).
    WorkerLoops,
    /// The threads of the workers' Kafka clients.
    WorkerClients,
    /// The publisher, the listener and their clients.
    Bench,
    /// The rest (the main thread, idle pools).
    Rest,
}

/// Which thread belongs to which part, from when they appeared.
struct Threads {
    before: BTreeSet<String>,
    mock: BTreeSet<String>,
    bench: BTreeSet<String>,
}

impl Threads {
    fn part(&self, tid: &str, name: &str) -> Part {
        if name.starts_with("fleet-worker") {
            Part::WorkerLoops
        } else if name.starts_with("bench-") || self.bench.contains(tid) {
            Part::Bench
        } else if name == "rdk:mock" {
            Part::Mock
        } else if self.mock.contains(tid) {
            Part::MockClient
        } else if self.before.contains(tid) {
            Part::Rest
        } else {
            // Created after the bench's clients: the workers' (their state readers included).
            Part::WorkerClients
        }
    }
}

/// CPU times at one moment: the machine's (busy, total) and this process's threads'.
struct CpuSample {
    machine: (f64, f64),
    process_s: f64,
    threads: HashMap<String, (String, f64)>,
}

impl CpuSample {
    fn take() -> Option<Self> {
        let machine = machine_cpu()?;
        let process_s = cpu_seconds(&std::fs::read_to_string("/proc/self/stat").ok()?)?;
        let mut threads = HashMap::new();
        for task in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
            let tid = task.file_name().to_string_lossy().into_owned();
            let name = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default().trim().to_string();
            let seconds = std::fs::read_to_string(task.path().join("stat")).ok().and_then(|t| cpu_seconds(&t));
            threads.insert(tid, (name, seconds.unwrap_or(0.0)));
        }
        Some(Self { machine, process_s, threads })
    }
}

/// Where the CPU went while the frames were published: seconds by part, the wall time, and
/// the share of the machine busy and busy with other processes.
struct CpuUse {
    by_part: HashMap<Part, f64>,
    wall_s: f64,
    busy: f64,
    others: f64,
}

impl CpuUse {
    fn between(before: &CpuSample, after: &CpuSample, threads: &Threads, pacer_s: f64, wall_s: f64) -> Self {
        let mut by_part: HashMap<Part, f64> = HashMap::new();
        for (tid, (name, seconds)) in &after.threads {
            let earlier = before.threads.get(tid).map_or(0.0, |(_, s)| *s);
            *by_part.entry(threads.part(tid, name)).or_default() += (seconds - earlier).max(0.0);
        }
        // The pacer's thread has ended by the second sample.
        *by_part.entry(Part::Bench).or_default() += pacer_s;
        let process_s = after.process_s - before.process_s;
        let (busy, total) = (after.machine.0 - before.machine.0, after.machine.1 - before.machine.1);
        Self { by_part, wall_s, busy: busy / total, others: ((busy - process_s) / total).max(0.0) }
    }

    fn note(&self, frames: usize) -> String {
        let part = |p: Part| self.by_part.get(&p).copied().unwrap_or(0.0);
        let show = |s: f64| format!("{:.0} µs ({:.2} cores)", s * 1e6 / frames as f64, s / self.wall_s);
        format!(
            "CPU per frame (all in this process): workers' loops {}, workers' Kafka clients {}, mock cluster's \
             thread {}, its client {}, publisher and listener {}, the rest {}; the CPUs {:.0} % busy, {:.0} % with \
             other processes{}",
            show(part(Part::WorkerLoops)),
            show(part(Part::WorkerClients)),
            show(part(Part::Mock)),
            show(part(Part::MockClient)),
            show(part(Part::Bench)),
            show(part(Part::Rest)),
            self.busy * 100.0,
            self.others * 100.0,
            if self.others > NOISY_NEIGHBOURS { ": the machine was shared, the figures are not clean" } else { "" }
        )
    }
}

/// The reports consumed, each with when it was polled: (when, key, payload).
type Heard = Vec<(Instant, Option<Vec<u8>>, Vec<u8>)>;

/// The reports' consumer, in a thread of its own.
struct Listener {
    stop: Arc<AtomicBool>,
    count: Arc<AtomicUsize>,
    thread: JoinHandle<Result<Heard>>,
}

impl Listener {
    /// Assigns every partition of the reports topic from the beginning; returns once
    /// assigned.
    fn start(bootstrap: &str, topic: &str) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let count = Arc::new(AtomicUsize::new(0));
        let (ready, on_ready) = mpsc::channel();
        let thread = {
            let (stop, count, bootstrap, topic) =
                (Arc::clone(&stop), Arc::clone(&count), bootstrap.to_string(), topic.to_string());
            std::thread::Builder::new().name("bench-listener".into()).spawn(move || -> Result<Heard> {
                let consumer: BaseConsumer = ClientConfig::new()
                    .set("bootstrap.servers", &bootstrap)
                    .set("group.id", "vistr-bench-reports")
                    .set("enable.auto.commit", "false")
                    .set("fetch.message.max.bytes", "67108864")
                    // The mock broker holds an empty fetch this long (the module docs).
                    .set("fetch.wait.max.ms", "1")
                    .create()
                    .context("the reports' consumer")?;
                let mut list = TopicPartitionList::new();
                for p in 0..PARTITIONS {
                    list.add_partition_offset(&topic, p, Offset::Beginning)?;
                }
                consumer.assign(&list)?;
                let _ = ready.send(());
                let mut heard = Vec::new();
                while !stop.load(Ordering::SeqCst) {
                    match consumer.poll(Duration::from_millis(20)) {
                        Some(Ok(message)) => {
                            let at = Instant::now();
                            heard.push((
                                at,
                                message.key().map(<[u8]>::to_vec),
                                message.payload().unwrap_or_default().to_vec(),
                            ));
                            count.fetch_add(1, Ordering::Relaxed);
                        }
                        Some(Err(e)) => eprintln!("fleet: the reports' consumer: {e}"),
                        None => {}
                    }
                }
                Ok(heard)
            })?
        };
        if on_ready.recv_timeout(START_WAIT).is_err() {
            let outcome = thread.join().map_err(|_| anyhow!("the reports' consumer panicked"))?;
            bail!("the reports' consumer did not start: {:?}", outcome.err());
        }
        Ok(Self { stop, count, thread })
    }

    fn heard(&self) -> usize {
        self.count.load(Ordering::Relaxed)
    }

    fn stop(self) -> Result<Heard> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().map_err(|_| anyhow!("the reports' consumer panicked"))?
    }
}

/// What a worker logged, and its partitions by its last assignment or revocation.
#[derive(Default)]
struct WorkerLog {
    lines: Vec<String>,
    /// `None` before its first assignment and after a revocation.
    partitions: Option<Vec<i32>>,
}

/// A fleet worker in a thread of its own.
struct Worker {
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<WorkerLog>>,
    thread: JoinHandle<Result<FleetCounts, vistr_live::fleet::FleetError>>,
}

/// The partitions of a worker's "partitions [0, 1] assigned" or "... revoked" line.
fn partitions_of(line: &str) -> Option<(Vec<i32>, bool)> {
    let rest = line.strip_prefix("partitions [")?;
    let (list, tail) = rest.split_once(']')?;
    let partitions = list
        .split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| p.trim().parse().ok())
        .collect::<Option<Vec<i32>>>()?;
    if tail.starts_with(" assigned") {
        Some((partitions, true))
    } else if tail.starts_with(" revoked") {
        Some((partitions, false))
    } else {
        None
    }
}

impl Worker {
    fn start(settings: FleetSettings, index: usize, started: Instant) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let log = Arc::new(Mutex::new(WorkerLog::default()));
        let sink: WatchLog = {
            let log = Arc::clone(&log);
            Arc::new(move |line: &str| {
                let mut log = log.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                match partitions_of(line) {
                    Some((partitions, true)) => log.partitions = Some(partitions),
                    Some((_, false)) => log.partitions = None,
                    None => {}
                }
                log.lines.push(format!("at {:.3} s: {line}", started.elapsed().as_secs_f64()));
            })
        };
        let thread = {
            let stop = Arc::clone(&stop);
            std::thread::Builder::new()
                .name(format!("fleet-worker-{index}"))
                .spawn(move || run_worker(&settings, &stop, sink))?
        };
        Ok(Self { stop, log, thread })
    }

    fn partitions(&self) -> Option<Vec<i32>> {
        self.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner).partitions.clone()
    }

    fn lines(&self) -> Vec<String> {
        self.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner).lines.clone()
    }
}

/// Waits until every worker holds partitions, each partition one worker's.
fn wait_for_assignment(workers: &[Worker]) -> Result<()> {
    let started = Instant::now();
    loop {
        let held: Vec<Option<Vec<i32>>> = workers.iter().map(Worker::partitions).collect();
        let all: Vec<i32> = held.iter().flatten().flatten().copied().collect();
        let distinct: BTreeSet<i32> = all.iter().copied().collect();
        let split = held.iter().all(|p| p.as_ref().is_some_and(|p| !p.is_empty()))
            && all.len() == distinct.len()
            && distinct == (0..PARTITIONS).collect();
        if split {
            return Ok(());
        }
        for (w, worker) in workers.iter().enumerate() {
            if worker.thread.is_finished() {
                bail!("worker {w} stopped before the partitions were split: {:#?}", worker.lines());
            }
        }
        if started.elapsed() > JOIN_WAIT {
            let lines: Vec<Vec<String>> = workers.iter().map(Worker::lines).collect();
            bail!("the workers did not split the {PARTITIONS} partitions within {JOIN_WAIT:?} ({held:?}): {lines:#?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What the publisher did.
struct Paced {
    start: Instant,
    published: Vec<Vec<Option<Instant>>>,
    lateness_ms: Vec<f64>,
    cpu_s: f64,
}

/// Produces one input message, waiting for room in a full queue.
fn send(
    producer: &ThreadedProducer<DefaultProducerContext>,
    topic: &str,
    cell: &str,
    kind: &str,
    payload: &[u8],
) -> Result<()> {
    let headers = OwnedHeaders::new().insert(Header { key: KIND_HEADER, value: Some(kind) });
    let mut record = BaseRecord::to(topic).key(cell).payload(payload).headers(headers);
    let started = Instant::now();
    loop {
        match producer.send(record) {
            Ok(()) => return Ok(()),
            Err((KafkaError::MessageProduction(RDKafkaErrorCode::QueueFull), back)) => {
                ensure!(started.elapsed() < DRAIN, "the producer's queue stayed full for {DRAIN:?}");
                record = back;
                std::thread::sleep(Duration::from_millis(1));
            }
            Err((e, _)) => bail!("cannot produce on {topic}: {e}"),
        }
    }
}

/// Produces every cell's frames on the live bench's schedule.
fn pace(
    producer: &ThreadedProducer<DefaultProducerContext>,
    topic: &str,
    ids: &[String],
    frames: &[FrameMessages],
) -> Result<Paced> {
    let cells = ids.len();
    let mut published = vec![vec![None::<Instant>; frames.len()]; cells];
    let mut lateness_ms = Vec::with_capacity(cells * frames.len());
    let start = Instant::now() + Duration::from_millis(100);
    for (k, messages) in frames.iter().enumerate() {
        for (c, id) in ids.iter().enumerate() {
            let due = start + Duration::from_secs_f64((k as f64 + c as f64 / cells as f64) / FPS);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            send(producer, topic, id, "encoder", &messages.reading)?;
            let sent = Instant::now();
            send(producer, topic, id, "mask", &messages.mask)?;
            published[c][k] = Some(sent);
            lateness_ms.push(sent.saturating_duration_since(due).as_secs_f64() * 1e3);
        }
    }
    let cpu_s = std::fs::read_to_string("/proc/thread-self/stat").ok().and_then(|t| cpu_seconds(&t)).unwrap_or(0.0);
    Ok(Paced { start, published, lateness_ms, cpu_s })
}

/// What one measurement saw.
struct Session {
    cells: usize,
    frames: usize,
    latency_ms: Vec<Vec<Option<f64>>>,
    repeated: usize,
    stray: usize,
    lateness_ms: Vec<f64>,
    counts: Vec<FleetCounts>,
    /// Each worker's log while the frames came (its joining left out), and in all.
    logs: Vec<(Vec<String>, usize)>,
    drained: Duration,
    cpu: Option<CpuUse>,
}

impl Session {
    /// Runs `cells` cells through a mock cluster and two workers of their own.
    fn run(load: &Workload, cells: usize, work: &Path) -> Result<Self> {
        let folder = work.join(format!("fleet-{cells}"));
        let models = folder.join("models");
        std::fs::create_dir_all(&models).with_context(|| models.display().to_string())?;
        let ids: Vec<String> = (0..cells).map(|c| format!("cell-{c:03}")).collect();
        for id in &ids {
            let path = models.join(format!("{id}.vmodel"));
            if std::fs::hard_link(&load.model, &path).is_err() {
                std::fs::copy(&load.model, &path).with_context(|| path.display().to_string())?;
            }
        }
        let topics = FleetTopics::new(vistr_live::protocol::DEFAULT_PREFIX);

        let before = threads();
        let cluster = MockCluster::new(BROKERS).context("the mock cluster")?;
        for (topic, partitions) in [
            (&topics.input, PARTITIONS),
            (&topics.reports, PARTITIONS),
            (&topics.state, PARTITIONS),
            (&topics.alarms, 1),
            (&topics.status, 1),
            (&topics.refused, 1),
        ] {
            cluster.create_topic(topic, partitions, 1).with_context(|| format!("creating {topic}"))?;
        }
        let bootstrap = cluster.bootstrap_servers();
        let mock: BTreeSet<String> = threads().difference(&before).cloned().collect();
        let producer: ThreadedProducer<DefaultProducerContext> = ClientConfig::new()
            .set("bootstrap.servers", &bootstrap)
            .set("message.max.bytes", "67108864")
            .set("linger.ms", "0")
            .create()
            .context("the cameras' producer")?;
        let listener = Listener::start(&bootstrap, &topics.reports)?;
        let bench: BTreeSet<String> = threads().difference(&before).filter(|t| !mock.contains(*t)).cloned().collect();
        let parts = Threads { before, mock, bench };

        let started = Instant::now();
        let mut settings = FleetSettings::new(&bootstrap, models);
        settings.angle_unit = load.unit;
        let workers =
            (0..WORKERS).map(|w| Worker::start(settings.clone(), w, started)).collect::<Result<Vec<Worker>>>()?;
        wait_for_assignment(&workers)?;
        let joined: Vec<usize> = workers.iter().map(|w| w.lines().len()).collect();
        eprintln!(
            "fleet: {cells} cells, {WORKERS} workers: partitions split {:?} after {:.1} s",
            workers.iter().map(Worker::partitions).collect::<Vec<_>>(),
            started.elapsed().as_secs_f64()
        );

        let frames = load.frames.len();
        let cpu_before = CpuSample::take();
        let Paced { start, published, lateness_ms, cpu_s: pacer_s } = std::thread::scope(|scope| {
            let pacer = std::thread::Builder::new()
                .name("bench-pacer".into())
                .spawn_scoped(scope, || pace(&producer, &topics.input, &ids, &load.frames))?;
            pacer.join().map_err(|_| anyhow!("the publisher panicked"))?
        })?;
        let cpu_after = CpuSample::take();
        let wall_s = start.elapsed().as_secs_f64();
        let cpu = cpu_before.zip(cpu_after).map(|(b, a)| CpuUse::between(&b, &a, &parts, pacer_s, wall_s));
        let last_published = Instant::now();
        let expected = cells * frames;
        while listener.heard() < expected && last_published.elapsed() < DRAIN {
            std::thread::sleep(Duration::from_millis(5));
        }
        let drained = last_published.elapsed();
        for worker in &workers {
            worker.stop.store(true, Ordering::SeqCst);
        }
        let mut counts = Vec::new();
        let mut logs = Vec::new();
        for (w, (worker, joined)) in workers.into_iter().zip(joined).enumerate() {
            let outcome = worker.thread.join().map_err(|_| anyhow!("worker {w} panicked"))?;
            let lines = worker.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner).lines.clone();
            counts.push(outcome.with_context(|| format!("worker {w} failed: {lines:#?}"))?);
            logs.push((lines[joined.min(lines.len())..].to_vec(), lines.len()));
        }
        // Reports of frames reported at the stop are still on their way.
        std::thread::sleep(Duration::from_millis(200));
        let heard = listener.stop()?;
        drop(producer);
        drop(cluster);

        let mut reports = Vec::with_capacity(heard.len());
        for (arrived, key, payload) in &heard {
            let value: serde_json::Value = serde_json::from_slice(payload).context("a report is not JSON")?;
            let cell = key.as_deref().and_then(|k| std::str::from_utf8(k).ok()).map(String::from);
            reports.push((*arrived, cell, value["frame"].as_u64()));
        }
        let (latency_ms, repeated, stray) = super::live::latencies(&reports, &ids, &published, frames);
        dump(&format!("fleet-cells-{cells}.csv"), start, &published, &latency_ms)?;
        Ok(Self { cells, frames, latency_ms, repeated, stray, lateness_ms, counts, logs, drained, cpu })
    }

    fn summary(&self) -> Summary {
        let (missing, mut notes) = heard_notes(&self.latency_ms, self.repeated, self.stray);
        let reported: u64 = self.counts.iter().map(|c| c.frames).sum();
        let refused: u64 = self.counts.iter().map(|c| c.refused).sum();
        let counted = reported == (self.cells * self.frames) as u64 && refused == 0;
        for (w, (counts, (lines, all))) in self.counts.iter().zip(&self.logs).enumerate() {
            notes.push(format!(
                "worker {w}: {} frames reported, {} refused, {} cell checkpoints, {} assignments; {all} lines logged",
                counts.frames, counts.refused, counts.checkpoints, counts.assignments
            ));
            notes.extend(
                lines.iter().take(5).map(|l| format!("worker {w} logged, after the partitions were split: {l}")),
            );
        }
        if let Some(cpu) = &self.cpu {
            notes.push(cpu.note(self.cells * self.frames));
        }
        let complete = missing == 0 && self.repeated == 0 && self.stray == 0 && counted;
        Summary::of(&self.latency_ms, &self.lateness_ms, complete, notes, self.drained)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_workers_assignment_lines_are_read() {
        assert_eq!(partitions_of("partitions [0, 1] assigned"), Some((vec![0, 1], true)));
        assert_eq!(partitions_of("partitions [] assigned"), Some((vec![], true)));
        assert_eq!(partitions_of("partitions [2] revoked: checkpointing their cells"), Some((vec![2], false)));
        assert_eq!(partitions_of("0 cell state(s) to resume in partitions [0, 1]"), None);
    }
}
