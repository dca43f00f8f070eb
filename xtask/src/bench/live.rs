//! The live figures of `cargo xtask bench` (and `cargo xtask bench --live` alone): how long
//! `vistr watch` takes from a camera's mask to its report, and how many cells at 30 fps two
//! cores carry, measured end to end through a real broker.
//!
//! **Method.** A detector is fitted once (vistr's default settings, on the 10 fit runs of the
//! simulated paper preset, seed 0: 480 x 640 masks at 30 fps; about 10 s) and saved to a
//! temporary model file every cell loads. The first 12 s of the first four-cycle holdout run
//! are the frames every cell sends: for frame `k`, its `encoder.csv` row (angles in the
//! dataset's unit) on `vistr/<cell>/encoder`, then its mask's PNG on `vistr/<cell>/mask`,
//! both QoS 1, the reading's time equal to the mask's so that each frame pairs exactly and
//! is decided as soon as its mask arrives.
//!
//! Each measurement with `N` cells starts its own mosquitto (Debian's; a missing broker is
//! an error) on a free loopback port, with no persistence and no queue limits, so that no
//! session of an earlier measurement lingers in it, and with `set_tcp_nodelay true`, as a
//! broker for live cells should be configured. With mosquitto's default (Nagle's algorithm
//! on its sockets) its answer to each keep-alive ping (`PINGRESP`, which the client does not
//! acknowledge at once) holds the next message to the watch back until the client's delayed
//! ACK, 40 ms later: measured at 1 cell, a frame of 40-45 ms every 5 s (the watch's
//! keep-alive), at its pings, and none with the option.
//!
//! `vistr_live::watch` runs in this process, in a thread of its own with its own stop flag,
//! as `vistr watch --config` would run it: `N` cells `cell-000`, ... on that broker, one
//! checkpoint (and journal) each in a temporary folder under `TMPDIR` (`/tmp` by default: a
//! disk, where each checkpoint is synced; `TMPDIR=/dev/shm` takes the disk out), the report
//! CSV there too. In-process rather than the `vistr` binary:
//! the bench then needs no build of another package (cargo would rebuild a tree with other
//! features), the watch's log says when it has subscribed without parsing a pipe, and its
//! per-cell outcomes (frames, refusals, duplicates) are checked directly; the watch still
//! talks to the broker over TCP exactly as the binary does.
//!
//! One publisher thread (its own MQTT connection, a camera and a controller for every cell)
//! paces the frames by the wall clock: cell `c`'s frame `k` is published at
//! `start + (k + c / N) / 30 s`, the cells evenly staggered within the frame period. A
//! listener (its own connection) subscribes to `vistr/+/report` at QoS 1 and timestamps
//! each report as it arrives. A frame's latency is from just before its mask is handed to
//! the publisher's client to its report's arrival at the listener: the broker's two hops,
//! the watch's routing and journal, the pairing, the PNG decode, the detector's frame, the
//! report CSV row and the JSON, all included. The first 2 s of frames are a warm-up and not
//! counted; the next 10 s (300 frames a cell) are.
//!
//! Everything runs on the same 2 cores: the broker, the publisher and the listener take
//! part of them, so the figures are those of the whole loop on one machine, a lower bound
//! for a watch with the machine to itself.
//!
//! **Figures.** `live/latency_p50_ms/cells_N` and `live/latency_p99_ms/cells_N` for 1 and 32
//! cells. `live/max_cells_30fps`: counts of cells are tried in increasing order (the
//! 32-cell measurement above, then [`LADDER`]), stopping at the first that is not
//! sustained; the figure is the largest sustained count. A count is **sustained** when,
//! over its measurement:
//!
//! - every frame published (warm-up included) has its report, and the watch counted no
//!   refusal or duplicate;
//! - the p99 latency of the window's last quarter is under [`MAX_P99_MS`] (250 ms), and its
//!   median no more than [`MAX_GROWTH_MS`] (one frame period, 33.3 ms) above the first
//!   quarter's. A watch short of its load by a fraction `f` falls behind by `30 f` frames
//!   each second, so over the 7.5 s between the quarters every latency grows by `7.5 f` s:
//!   the margin catches a shortfall of about 0.5 % and above. The median, because a backlog
//!   moves all of the distribution while the p99 of a quarter (75 frames for one cell) is
//!   its largest value, one stall; an absolute margin rather than a ratio, because
//!   latencies of a few milliseconds double with scheduling noise alone;
//! - the publisher kept its schedule (p99 lateness under one frame period), so that the
//!   load offered was really 30 fps a cell.
//!
//! Each measurement prints its figures and verdict, and where the CPU went while the frames
//! were published (from `/proc`: the watch's, the broker's and the publisher's and
//! listener's CPU time per frame, and the share of the machine other processes took; above
//! 5 % the measurement is flagged as shared). With `VISTR_BENCH_LIVE_DUMP=DIR` set, each
//! measurement's frames (cell, frame, when published, latency) are written to
//! `DIR/cells-N.csv`, for a closer look.
//!
//! The figures are kept as measured, not normalised by the reference workload: a latency
//! through a broker and a count of cells are properties of the whole loop on 2 cores, not
//! CPU times that scale with the machine's speed ([`super::Figure::as_measured`]).

use std::collections::HashMap;
use std::fmt::Write as _;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail, ensure};
use rumqttc::{Client, Connection, Event, MqttOptions, Packet, Publish, QoS, RecvTimeoutError};
use vistr_data::{AngleUnit, CacheLocation, Dataset, OpenOptions, RunKind, Split};
use vistr_detect::{DetectorSettings, ModelInfo, TrainingRun};
use vistr_live::protocol::{encode_mask, encode_reading};
use vistr_live::{BrokerSpec, CellConfig, CellOutcome, FeedSpec, FollowSettings, MqttSecurity, WatchConfig, WatchLog};

use super::Figure;

/// The prefix of the live figures.
pub const PREFIX: &str = "live/";
/// Each cell's frame rate.
pub(super) const FPS: f64 = 30.0;
/// Frames sent before the measured window.
pub(super) const WARMUP_FRAMES: usize = 60;
/// Frames measured, per cell.
const WINDOW_FRAMES: usize = 300;
/// The cell counts whose latencies are figures.
const LATENCY_CELLS: [usize; 2] = [1, 32];
/// The counts tried after 32 for the largest sustained one, in order.
pub const LADDER: [usize; 8] = [48, 64, 96, 112, 128, 160, 192, 256];
/// The largest p99 latency of a window's last quarter of a sustained count.
pub const MAX_P99_MS: f64 = 250.0;
/// How much the last quarter's median latency may exceed the first's: one frame period.
pub const MAX_GROWTH_MS: f64 = 1000.0 / FPS;
/// The share of the machine other processes may use before a measurement is called shared.
pub(super) const NOISY_NEIGHBOURS: f64 = 0.05;
/// How long the reports may take to arrive after the last frame was published.
pub(super) const DRAIN: Duration = Duration::from_secs(10);
/// How long the broker, the listener and the watch may take to start.
pub(super) const START_WAIT: Duration = Duration::from_secs(30);

/// Measures the live figures (see the module docs) when `live`, then the fleet's
/// ([`super::fleet`]) when `fleet`, both on one fit and one set of frames.
///
/// # Errors
/// No mosquitto, a dataset or fit that fails, a broker or watch that does not start, a watch
/// that fails while it runs; the fleet's errors (`fleet::figures`).
pub fn figures(live: bool, fleet: bool) -> Result<Vec<Figure>> {
    let mosquitto = if live {
        Some(crate::test::mosquitto().ok_or_else(|| {
            anyhow!("mosquitto is not installed: `cargo xtask test` installs it (apt-get install -y mosquitto)")
        })?)
    } else {
        None
    };
    let work = WorkDir::new()?;
    let load = Workload::prepare(&work.0)?;
    let live_figures = match &mosquitto {
        Some(mosquitto) => live_figures(&work.0, &load, mosquitto)?,
        None => Vec::new(),
    };
    Ok([live_figures, fleet_figures(fleet, &work.0, &load)?].concat())
}

/// The fleet figures when wanted, on xtask built with Kafka.
#[cfg(feature = "kafka")]
fn fleet_figures(wanted: bool, work: &Path, load: &Workload) -> Result<Vec<Figure>> {
    if wanted { super::fleet::figures(work, load) } else { Ok(Vec::new()) }
}

/// Without Kafka, the fleet figures are said to be skipped.
#[cfg(not(feature = "kafka"))]
fn fleet_figures(wanted: bool, _work: &Path, _load: &Workload) -> Result<Vec<Figure>> {
    if wanted {
        eprintln!(
            "fleet figures skipped: xtask was built without Kafka (cargo run --release -p xtask --features kafka -- bench --live)"
        );
    }
    Ok(Vec::new())
}

/// The live figures, through a mosquitto of each measurement's own.
fn live_figures(work: &Path, load: &Workload, mosquitto: &Path) -> Result<Vec<Figure>> {
    let mut figures = Vec::new();
    let mut sustained = 0;
    let mut failed = false;
    for cells in LATENCY_CELLS {
        let session = Session::run(load, cells, work, mosquitto)?;
        let summary = session.summary();
        summary.print("live", cells);
        figures.push(Figure::as_measured(format!("{PREFIX}latency_p50_ms/cells_{cells}"), summary.p50_ms, "ms"));
        figures.push(Figure::as_measured(format!("{PREFIX}latency_p99_ms/cells_{cells}"), summary.p99_ms, "ms"));
        if summary.sustained() && !failed {
            sustained = cells;
        } else {
            failed = true;
        }
    }
    if !failed {
        sustained = climb("live", sustained, |cells| Ok(Session::run(load, cells, work, mosquitto)?.summary()))?;
    }
    figures.push(Figure::as_measured(format!("{PREFIX}max_cells_30fps"), sustained as f64, "cells"));
    Ok(figures)
}

/// What the reports heard say of a measurement: the frames never reported, and notes on
/// those and on reports heard twice or of no frame published.
pub(super) fn heard_notes(latency_ms: &[Vec<Option<f64>>], repeated: usize, stray: usize) -> (usize, Vec<String>) {
    let missing = latency_ms.iter().flatten().filter(|l| l.is_none()).count();
    let total: usize = latency_ms.iter().map(Vec::len).sum();
    let mut notes = Vec::new();
    if missing > 0 {
        notes.push(format!("{missing} of {total} reports never heard"));
    }
    if repeated > 0 || stray > 0 {
        notes.push(format!("{repeated} reports heard twice, {stray} of no frame published"));
    }
    (missing, notes)
}

/// The most cells sustained, from `sustained` up: each count of [`LADDER`] measured in
/// turn until one is not sustained.
pub(super) fn climb(
    label: &str,
    mut sustained: usize,
    mut measure: impl FnMut(usize) -> Result<Summary>,
) -> Result<usize> {
    for cells in LADDER {
        let summary = measure(cells)?;
        summary.print(label, cells);
        if !summary.sustained() {
            return Ok(sustained);
        }
        sustained = cells;
    }
    eprintln!("{label}: every count tried was sustained: {sustained} is a lower bound");
    Ok(sustained)
}

/// A temporary folder of this run, removed at the end.
pub(super) struct WorkDir(PathBuf);

impl WorkDir {
    fn new() -> Result<Self> {
        let path = std::env::temp_dir().join(format!("vistr-bench-live-{}", std::process::id()));
        if path.exists() {
            std::fs::remove_dir_all(&path).with_context(|| format!("cannot clear {}", path.display()))?;
        }
        std::fs::create_dir_all(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One frame's messages, as every cell sends them.
pub(super) struct FrameMessages {
    pub(super) reading: Vec<u8>,
    pub(super) mask: Vec<u8>,
}

/// What every measurement sends: the fitted model and the frames.
pub(super) struct Workload {
    pub(super) model: PathBuf,
    pub(super) unit: AngleUnit,
    pub(super) frames: Vec<FrameMessages>,
}

impl Workload {
    /// Fits the default detector on the paper preset's fit runs and reads the first frames
    /// of its first nominal holdout run long enough.
    fn prepare(work: &Path) -> Result<Self> {
        let data = crate::eval::simulated(vistr_sim::Preset::Paper, 0)?;
        let dataset = Dataset::load(&data, &OpenOptions { cache: CacheLocation::BesideDataset })
            .map_err(|errors| anyhow!("{}: {} problem(s), first: {}", data.display(), errors.len(), errors[0]))?;
        let info = dataset.info();
        ensure!((info.fps - FPS).abs() < 1e-9, "{}: {} fps, the live figures are at {FPS}", data.display(), info.fps);
        let started = Instant::now();
        let runs = dataset.fit_runs().map(|run| TrainingRun::from_run(run, || {})).collect::<Result<Vec<_>, _>>()?;
        let detector = DetectorSettings::default().fit(ModelInfo::of_dataset(info), &runs, &|_, _, _| {})?;
        drop(runs);
        let model = work.join("cell.vmodel");
        detector.save(&model)?;
        eprintln!(
            "live: fitted vistr's default detector on {} fit runs of the paper preset in {:.1} s",
            dataset.fit_runs().count(),
            started.elapsed().as_secs_f64()
        );
        let needed = WARMUP_FRAMES + WINDOW_FRAMES;
        let run = dataset
            .runs()
            .iter()
            .find(|r| {
                matches!(r.info().kind, RunKind::Nominal { split: Split::Holdout })
                    && r.info().fault.is_none()
                    && r.len() >= needed
            })
            .ok_or_else(|| anyhow!("{}: no nominal holdout run of {needed} frames", data.display()))?;
        let encoder = std::fs::read_to_string(run.dir().join(vistr_data::ENCODER_FILE))
            .with_context(|| format!("{}: encoder.csv", run.dir().display()))?;
        let mut frames = Vec::with_capacity(needed);
        for (k, row) in encoder.lines().skip(1).take(needed).enumerate() {
            let fields: Vec<&str> = row.split(',').collect();
            let parse = |f: &str| f.parse::<f64>().with_context(|| format!("{}: row {k}: `{f}`", run.id()));
            ensure!(fields.len() > 2 && fields[0] == k.to_string(), "{}: row {k} is not frame {k}", run.id());
            let time_s = parse(fields[1])?;
            let angles = fields[2..].iter().map(|f| parse(f)).collect::<Result<Vec<f64>>>()?;
            let path = &run.mask_files()[k].path;
            let png = std::fs::read(path).with_context(|| path.display().to_string())?;
            frames.push(FrameMessages {
                reading: encode_reading(time_s, &angles),
                mask: encode_mask(k as u64, time_s, &png),
            });
        }
        ensure!(frames.len() == needed, "{}: {} rows, not {needed}", run.id(), frames.len());
        Ok(Self { model, unit: info.angle_unit, frames })
    }
}

/// A mosquitto of the measurement's own on a free loopback port, killed when dropped.
struct Broker {
    child: Child,
    port: u16,
}

impl Broker {
    fn start(mosquitto: &Path, folder: &Path) -> Result<Self> {
        let port = TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
        let conf = folder.join("mosquitto.conf");
        let text = format!(
            "listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n\
             max_queued_messages 0\nmax_inflight_messages 0\nset_tcp_nodelay true\nuser root\n"
        );
        std::fs::write(&conf, text).with_context(|| conf.display().to_string())?;
        let child = Command::new(mosquitto)
            .arg("-c")
            .arg(&conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot start {}", mosquitto.display()))?;
        let mut broker = Self { child, port };
        let started = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            if let Some(status) = broker.child.try_wait()? {
                bail!("mosquitto exited ({status}) before listening on {port}");
            }
            ensure!(started.elapsed() < START_WAIT, "mosquitto did not listen on {port}");
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(broker)
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A client with a large enough packet size, tcp nodelay and room for many messages in flight.
fn client(id: &str, port: u16) -> (Client, Connection) {
    let mut options = MqttOptions::new(id, "127.0.0.1", port);
    options.set_max_packet_size(1 << 24, 1 << 24).set_keep_alive(Duration::from_secs(30)).set_inflight(1000);
    let (client, mut connection) = Client::new(options, 100_000);
    let mut network = connection.eventloop.network_options();
    network.set_tcp_nodelay(true);
    connection.eventloop.set_network_options(network);
    (client, connection)
}

/// The reports heard, each with when it arrived.
struct Listener {
    stop: Arc<AtomicBool>,
    count: Arc<AtomicUsize>,
    thread: JoinHandle<Vec<(Instant, Publish)>>,
}

impl Listener {
    /// Subscribes to every cell's reports; returns once the broker acknowledged the
    /// subscription.
    fn start(port: u16) -> Result<Self> {
        let (client, mut connection) = client("vistr-bench-listener", port);
        client.subscribe("vistr/+/report", QoS::AtLeastOnce)?;
        let stop = Arc::new(AtomicBool::new(false));
        let count = Arc::new(AtomicUsize::new(0));
        let (subscribed, on_subscribed) = mpsc::channel();
        let thread = {
            let (stop, count) = (Arc::clone(&stop), Arc::clone(&count));
            std::thread::Builder::new().name("bench-listener".into()).spawn(move || {
                let _client = client;
                let mut heard = Vec::new();
                while !stop.load(Ordering::SeqCst) {
                    match connection.recv_timeout(Duration::from_millis(50)) {
                        Ok(Ok(Event::Incoming(Packet::Publish(p)))) => {
                            heard.push((Instant::now(), p));
                            count.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(Ok(Event::Incoming(Packet::SubAck(_)))) => {
                            let _ = subscribed.send(());
                        }
                        Ok(Ok(_)) | Err(_) => {}
                        Ok(Err(_)) => std::thread::sleep(Duration::from_millis(50)),
                    }
                }
                heard
            })?
        };
        on_subscribed.recv_timeout(START_WAIT).context("the report listener was not subscribed")?;
        Ok(Self { stop, count, thread })
    }

    fn heard(&self) -> usize {
        self.count.load(Ordering::Relaxed)
    }

    fn stop(self) -> Result<Vec<(Instant, Publish)>> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().map_err(|_| anyhow!("the report listener panicked"))
    }
}

/// A running watch, in a thread of its own.
struct Watch {
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<Vec<String>>>,
    thread: JoinHandle<Result<Vec<CellOutcome>, vistr_live::WatchError>>,
}

impl Watch {
    /// Starts the watch of `config`; returns once it has subscribed.
    fn start(config: WatchConfig) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let lines = Arc::new(Mutex::new(Vec::new()));
        let (subscribed, on_subscribed) = mpsc::channel();
        let log: WatchLog = {
            let (lines, subscribed) = (Arc::clone(&lines), Mutex::new(subscribed));
            let started = Instant::now();
            Arc::new(move |line: &str| {
                if line.starts_with("subscribed to") {
                    let _ = subscribed.lock().unwrap_or_else(std::sync::PoisonError::into_inner).send(());
                    return;
                }
                let line = format!("at {:.3} s: {line}", started.elapsed().as_secs_f64());
                lines.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(line);
            })
        };
        let thread = {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || vistr_live::watch(&config, FollowSettings::default(), &stop, log))
        };
        let started = Instant::now();
        loop {
            if on_subscribed.recv_timeout(Duration::from_millis(50)).is_ok() {
                return Ok(Self { stop, log: lines, thread });
            }
            if thread.is_finished() {
                let outcome = thread.join().map_err(|_| anyhow!("the watch panicked"))?;
                bail!("the watch stopped before subscribing: {:?}", outcome.map_err(|e| e.to_string()));
            }
            ensure!(started.elapsed() < START_WAIT, "the watch did not subscribe within {START_WAIT:?}");
        }
    }

    /// Stops it gracefully (every frame received is reported first): each cell's outcome, the
    /// lines it logged while running, and those it logged while stopping.
    fn stop(self) -> Result<(Vec<CellOutcome>, Vec<String>, Vec<String>)> {
        let running = std::mem::take(&mut *self.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner));
        self.stop.store(true, Ordering::SeqCst);
        let outcomes = self.thread.join().map_err(|_| anyhow!("the watch panicked"))?.context("the watch failed")?;
        let stopping = std::mem::take(&mut *self.log.lock().unwrap_or_else(std::sync::PoisonError::into_inner));
        Ok((outcomes, running, stopping))
    }
}

/// What one measurement saw.
struct Session {
    frames: usize,
    /// `[cell][frame]`: the latency, ms, of the report heard first.
    latency_ms: Vec<Vec<Option<f64>>>,
    /// Reports heard again for a (cell, frame) already heard.
    repeated: usize,
    /// Reports of no frame published.
    stray: usize,
    /// How late the publisher was on its schedule, ms, each mask.
    lateness_ms: Vec<f64>,
    /// The watch's outcome per cell.
    outcomes: Vec<CellOutcome>,
    /// The watch's log while the frames came, but its subscription, each line with its time
    /// since the watch started.
    log: Vec<String>,
    /// What it logged while stopping.
    stop_log: Vec<String>,
    /// How long the reports took to arrive after the last frame was published.
    drained: Duration,
    /// Where the CPU went while the frames were published.
    cpu: Option<CpuUse>,
}

impl Session {
    /// Runs `cells` cells through a broker of their own for the workload's frames.
    fn run(load: &Workload, cells: usize, work: &Path, mosquitto: &Path) -> Result<Self> {
        let folder = work.join(format!("cells-{cells}"));
        std::fs::create_dir_all(&folder).with_context(|| folder.display().to_string())?;
        let broker = Broker::start(mosquitto, &folder)?;
        let spec = BrokerSpec { host: "127.0.0.1".into(), port: broker.port, prefix: "vistr".into(), tls: false };
        let ids: Vec<String> = (0..cells).map(|c| format!("cell-{c:03}")).collect();
        let config = WatchConfig {
            out: folder.join("reports.csv"),
            client_id: "vistr-bench-watch".into(),
            cells: ids
                .iter()
                .map(|id| CellConfig {
                    id: id.clone(),
                    model: load.model.clone(),
                    feed: FeedSpec::Mqtt(spec.clone()),
                    checkpoint: folder.join(format!("{id}.ckpt")),
                    angle_unit: load.unit,
                    max_skew_s: None,
                })
                .collect(),
            mqtt: MqttSecurity::default(),
        };
        let listener = Listener::start(broker.port)?;
        let watch = Watch::start(config)?;
        let (publisher, mut connection) = client("vistr-bench-camera", broker.port);
        let polling = Arc::new(AtomicBool::new(true));
        let poller = {
            let polling = Arc::clone(&polling);
            std::thread::Builder::new().name("bench-camera".into()).spawn(move || {
                while polling.load(Ordering::SeqCst) {
                    match connection.recv_timeout(Duration::from_millis(50)) {
                        Ok(Ok(_)) | Err(RecvTimeoutError::Timeout) => {}
                        Err(RecvTimeoutError::Disconnected) => return,
                        Ok(Err(_)) => std::thread::sleep(Duration::from_millis(50)),
                    }
                }
            })?
        };

        let frames = load.frames.len();
        let topics: Vec<(String, String)> =
            ids.iter().map(|id| (format!("vistr/{id}/encoder"), format!("vistr/{id}/mask"))).collect();
        // In a thread of its own, named, so that a profile tells its share from the watch's.
        let before = CpuSample::take(broker.child.id());
        let Paced { start, published, lateness_ms, cpu_s: pacer_s } = std::thread::scope(|scope| {
            let pacer = std::thread::Builder::new()
                .name("bench-pacer".into())
                .spawn_scoped(scope, || pace(&publisher, &topics, &load.frames))?;
            pacer.join().map_err(|_| anyhow!("the publisher panicked"))?
        })?;
        let after = CpuSample::take(broker.child.id());
        let cpu = before.zip(after).map(|(b, a)| CpuUse::between(&b, &a, pacer_s, cells * frames));
        let last_published = Instant::now();
        let expected = cells * frames;
        while listener.heard() < expected && last_published.elapsed() < DRAIN {
            std::thread::sleep(Duration::from_millis(5));
        }
        let drained = last_published.elapsed();
        let (outcomes, log, stop_log) = watch.stop()?;
        // Reports of frames reported at the stop are still on their way.
        std::thread::sleep(Duration::from_millis(200));
        let heard = listener.stop()?;
        polling.store(false, Ordering::SeqCst);
        drop(publisher);
        poller.join().map_err(|_| anyhow!("the publisher's connection panicked"))?;
        drop(broker);

        let mut reports = Vec::with_capacity(heard.len());
        for (arrived, report) in &heard {
            let value: serde_json::Value = serde_json::from_slice(&report.payload)
                .with_context(|| format!("a report on {} is not JSON", report.topic))?;
            reports.push((*arrived, value["cell"].as_str().map(String::from), value["frame"].as_u64()));
        }
        let (latency_ms, repeated, stray) = latencies(&reports, &ids, &published, frames);
        dump(&format!("cells-{cells}.csv"), start, &published, &latency_ms)?;
        Ok(Self { frames, latency_ms, repeated, stray, lateness_ms, outcomes, log, stop_log, drained, cpu })
    }

    fn summary(&self) -> Summary {
        let (missing, mut notes) = heard_notes(&self.latency_ms, self.repeated, self.stray);
        for outcome in &self.outcomes {
            let counts = outcome.counts;
            if counts.frames != self.frames as u64 || counts.refused > 0 || counts.duplicates > 0 || counts.degraded > 0
            {
                notes.push(format!(
                    "cell {}: {} frames reported of {}, {} degraded, {} refused, {} duplicates",
                    outcome.cell, counts.frames, self.frames, counts.degraded, counts.refused, counts.duplicates
                ));
            }
        }
        notes.extend(self.log.iter().take(5).map(|l| format!("watch log: {l}")));
        if let Some(first) = self.stop_log.first() {
            // vistr-live's link logs its own disconnection at a graceful stop as the broker going away.
            notes.push(format!("the watch logged {} line(s) while stopping, first: {first}", self.stop_log.len()));
        }
        if let Some(cpu) = self.cpu {
            notes.push(format!(
                "CPU per frame: watch {:.0} µs, broker {:.0} µs, publisher and listener {:.0} µs; the CPUs {:.0} % busy, \
                 {:.0} % with other processes{}",
                cpu.watch_us,
                cpu.broker_us,
                cpu.bench_us,
                cpu.busy * 100.0,
                cpu.others * 100.0,
                if cpu.others > NOISY_NEIGHBOURS { ": the machine was shared, the figures are not clean" } else { "" }
            ));
        }
        let complete = missing == 0 && self.repeated == 0 && self.stray == 0;
        Summary::of(&self.latency_ms, &self.lateness_ms, complete, notes, self.drained)
    }
}

/// What the publisher did.
struct Paced {
    /// The schedule's start.
    start: Instant,
    /// `[cell][frame]`: when each mask was handed to the client.
    published: Vec<Vec<Option<Instant>>>,
    /// How late each was on its schedule, ms.
    lateness_ms: Vec<f64>,
    /// The CPU time of the publishing thread, seconds (0 where /proc cannot say).
    cpu_s: f64,
}

/// Writes a measurement's frames (cell, frame, when published, latency) to `DIR/name` when
/// `VISTR_BENCH_LIVE_DUMP=DIR` is set.
pub(super) fn dump(
    name: &str,
    start: Instant,
    published: &[Vec<Option<Instant>>],
    latency_ms: &[Vec<Option<f64>>],
) -> Result<()> {
    let Some(dump) = std::env::var_os("VISTR_BENCH_LIVE_DUMP") else { return Ok(()) };
    let path = Path::new(&dump).join(name);
    let mut text = String::from("cell,frame,published_s,latency_ms\n");
    for (c, (sent, latency)) in published.iter().zip(latency_ms).enumerate() {
        for (k, (sent, latency)) in sent.iter().zip(latency).enumerate() {
            let sent = sent.map_or(f64::NAN, |t| t.saturating_duration_since(start).as_secs_f64());
            let _ = writeln!(text, "{c},{k},{sent:.6},{}", latency.map_or(String::new(), |l| format!("{l:.4}")));
        }
    }
    std::fs::write(&path, text).with_context(|| path.display().to_string())
}

/// Publishes every cell's frames on schedule, cell `c`'s frame `k` at
/// `start + (k + c / cells) / FPS`.
fn pace(publisher: &Client, topics: &[(String, String)], frames: &[FrameMessages]) -> Result<Paced> {
    let cells = topics.len();
    let mut published = vec![vec![None::<Instant>; frames.len()]; cells];
    let mut lateness_ms = Vec::with_capacity(cells * frames.len());
    let start = Instant::now() + Duration::from_millis(100);
    for (k, messages) in frames.iter().enumerate() {
        for (c, (encoder, mask)) in topics.iter().enumerate() {
            let due = start + Duration::from_secs_f64((k as f64 + c as f64 / cells as f64) / FPS);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            publisher.publish(encoder.as_str(), QoS::AtLeastOnce, false, messages.reading.clone())?;
            let sent = Instant::now();
            publisher.publish(mask.as_str(), QoS::AtLeastOnce, false, messages.mask.clone())?;
            published[c][k] = Some(sent);
            lateness_ms.push(sent.saturating_duration_since(due).as_secs_f64() * 1e3);
        }
    }
    let cpu_s = std::fs::read_to_string("/proc/thread-self/stat").ok().and_then(|t| cpu_seconds(&t)).unwrap_or(0.0);
    Ok(Paced { start, published, lateness_ms, cpu_s })
}

/// Clock ticks a second of `/proc`'s CPU times (`USER_HZ`, 100 on every Linux).
const TICKS_PER_S: f64 = 100.0;

/// The machine's busy and total CPU time, seconds, over all CPUs (from `/proc/stat`).
pub(super) fn machine_cpu() -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let ticks: Vec<f64> = stat.lines().next()?.split_whitespace().skip(1).filter_map(|t| t.parse().ok()).collect();
    // user nice system idle iowait irq softirq steal
    let busy = [0, 1, 2, 5, 6, 7].iter().filter_map(|&k| ticks.get(k)).sum::<f64>() / TICKS_PER_S;
    let total = busy + ticks.get(3)? / TICKS_PER_S + ticks.get(4)? / TICKS_PER_S;
    Some((busy, total))
}

/// The user + system CPU time of a `/proc/.../stat` line, seconds.
pub(super) fn cpu_seconds(stat: &str) -> Option<f64> {
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / TICKS_PER_S)
}

/// CPU times from `/proc` at one moment (Linux only).
struct CpuSample {
    /// The machine's busy and total CPU time, seconds, over all CPUs.
    machine: (f64, f64),
    /// This process.
    process_s: f64,
    /// This process's threads named `bench-*`, and the main thread, by thread id.
    bench: HashMap<String, f64>,
    /// The broker.
    broker_s: f64,
}

impl CpuSample {
    fn take(broker: u32) -> Option<Self> {
        let (busy, total) = machine_cpu()?;
        let process_s = cpu_seconds(&std::fs::read_to_string("/proc/self/stat").ok()?)?;
        let main = std::process::id().to_string();
        let mut bench = HashMap::new();
        for task in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
            let tid = task.file_name().to_string_lossy().into_owned();
            let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
            if comm.starts_with("bench-") || tid == main {
                let seconds = std::fs::read_to_string(task.path().join("stat")).ok().and_then(|t| cpu_seconds(&t));
                bench.insert(tid, seconds.unwrap_or(0.0));
            }
        }
        let broker_s = cpu_seconds(&std::fs::read_to_string(format!("/proc/{broker}/stat")).ok()?)?;
        Some(Self { machine: (busy, total), process_s, bench, broker_s })
    }
}

/// CPU time per frame while the frames were published, µs, and the machine's share used by
/// other processes.
#[derive(Clone, Copy, Debug)]
struct CpuUse {
    watch_us: f64,
    bench_us: f64,
    broker_us: f64,
    /// The share of all CPUs busy, and the share busy with other processes.
    busy: f64,
    others: f64,
}

impl CpuUse {
    fn between(before: &CpuSample, after: &CpuSample, pacer_s: f64, frames: usize) -> Self {
        let bench_s =
            pacer_s + after.bench.iter().map(|(tid, s)| s - before.bench.get(tid).copied().unwrap_or(0.0)).sum::<f64>();
        let process_s = after.process_s - before.process_s;
        let broker_s = after.broker_s - before.broker_s;
        let (busy, total) = (after.machine.0 - before.machine.0, after.machine.1 - before.machine.1);
        let per_frame = |s: f64| s.max(0.0) * 1e6 / frames as f64;
        Self {
            watch_us: per_frame(process_s - bench_s),
            bench_us: per_frame(bench_s),
            broker_us: per_frame(broker_s),
            busy: busy / total,
            others: ((busy - process_s - broker_s) / total).max(0.0),
        }
    }
}

/// A measurement's figures and verdict.
pub(super) struct Summary {
    pub(super) p50_ms: f64,
    pub(super) p99_ms: f64,
    max_ms: f64,
    /// (p50, p99) of the window's first and last quarters, ms.
    quarters: [(f64, f64); 2],
    lateness_p99_ms: f64,
    complete: bool,
    notes: Vec<String>,
    drained: Duration,
}

impl Summary {
    /// The figures of latencies `[cell][frame]` (ms, `None` for a report never heard; the
    /// first [`WARMUP_FRAMES`] of each cell not counted) and the publisher's lateness (ms, each
    /// mask); `complete` when every report was heard once.
    pub(super) fn of(
        latency_ms: &[Vec<Option<f64>>],
        lateness_ms: &[f64],
        complete: bool,
        notes: Vec<String>,
        drained: Duration,
    ) -> Self {
        let frames = latency_ms.first().map_or(0, Vec::len);
        let measured = |from: usize, to: usize| -> Vec<f64> {
            let mut values: Vec<f64> =
                latency_ms.iter().flat_map(|cell| cell[from..to].iter().flatten().copied()).collect();
            values.sort_by(f64::total_cmp);
            values
        };
        let window = measured(WARMUP_FRAMES, frames);
        let quarter = WINDOW_FRAMES / 4;
        let first = measured(WARMUP_FRAMES, WARMUP_FRAMES + quarter);
        let last = measured(frames - quarter, frames);
        let quarters = [&first, &last].map(|q| (percentile(q, 50.0), percentile(q, 99.0)));
        let mut lateness = lateness_ms.to_vec();
        lateness.sort_by(f64::total_cmp);
        Self {
            p50_ms: percentile(&window, 50.0),
            p99_ms: percentile(&window, 99.0),
            max_ms: window.last().copied().unwrap_or(f64::NAN),
            quarters,
            lateness_p99_ms: percentile(&lateness, 99.0),
            complete,
            notes,
            drained,
        }
    }

    /// Every report heard once, no growing backlog, the publisher on schedule.
    pub(super) fn sustained(&self) -> bool {
        let [(first_p50, _), (last_p50, last_p99)] = self.quarters;
        self.complete
            && last_p99 < MAX_P99_MS
            && last_p50 - first_p50 <= MAX_GROWTH_MS
            && self.lateness_p99_ms < 1000.0 / FPS
    }

    /// Prints the figures and verdict, and the notes, each line starting with `label:`.
    pub(super) fn print(&self, label: &str, cells: usize) {
        eprintln!(
            "{label}: {cells:>3} cells at {FPS} fps: latency p50 {:.2} ms, p99 {:.2} ms, max {:.1} ms; first / last quarter \
             p50 {:.2} / {:.2} ms, p99 {:.2} / {:.2} ms; publisher p99 lateness {:.2} ms; reports drained {:.2} s after \
             the last frame: {}",
            self.p50_ms,
            self.p99_ms,
            self.max_ms,
            self.quarters[0].0,
            self.quarters[1].0,
            self.quarters[0].1,
            self.quarters[1].1,
            self.lateness_p99_ms,
            self.drained.as_secs_f64(),
            if self.sustained() { "sustained" } else { "NOT sustained" }
        );
        for note in &self.notes {
            eprintln!("{label}:     {note}");
        }
    }
}

/// The nearest-rank percentile of sorted values (NaN for none).
pub(super) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Each frame's latency from its publication to its report's arrival, by cell and frame, from
/// the reports heard as (arrival, cell id, frame): with the count of frames reported more
/// than once (the first arrival counts) and of reports of no frame published ("stray").
pub(super) fn latencies(
    reports: &[(Instant, Option<String>, Option<u64>)],
    ids: &[String],
    published: &[Vec<Option<Instant>>],
    frames: usize,
) -> (Vec<Vec<Option<f64>>>, usize, usize) {
    let index: HashMap<&str, usize> = ids.iter().enumerate().map(|(c, id)| (id.as_str(), c)).collect();
    let mut latency_ms = vec![vec![None; frames]; ids.len()];
    let (mut repeated, mut stray) = (0, 0);
    for (arrived, cell, frame) in reports {
        let cell = cell.as_deref().and_then(|id| index.get(id).copied());
        let frame = frame.and_then(|f| usize::try_from(f).ok()).filter(|&f| f < frames);
        let (Some(c), Some(k)) = (cell, frame) else {
            stray += 1;
            continue;
        };
        let Some(sent) = published[c][k] else {
            stray += 1;
            continue;
        };
        match &mut latency_ms[c][k] {
            Some(_) => repeated += 1,
            slot => *slot = Some(arrived.saturating_duration_since(sent).as_secs_f64() * 1e3),
        }
    }
    (latency_ms, repeated, stray)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let values: Vec<f64> = (1..=100).map(f64::from).collect();
        assert!((percentile(&values, 50.0) - 50.0).abs() < 1e-12);
        assert!((percentile(&values, 99.0) - 99.0).abs() < 1e-12);
        assert!((percentile(&values[..1], 99.0) - 1.0).abs() < 1e-12);
        assert!(percentile(&[], 50.0).is_nan());
    }
}
