//! `vistr watch`: every configured cell started (or refused) before any runs, then all of
//! them run side by side, one thread each, into one report CSV, until their feeds end or
//! the process is asked to stop.
//!
//! The report is appended to: a restarted watch goes on in the same file. A last row cut
//! short by a crash is removed first (its frame comes after the checkpoint, so it is
//! reported again); the header is written only to an empty file, and a file whose header
//! is another report's is refused.

use std::collections::HashMap;
use std::fs::OpenOptions;
use std::io::{BufRead, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crate::cell::{BrokerAttachment, Cell, CellCounts, CellError};
use crate::config::{FeedSpec, WatchConfig};
use crate::follow::FollowSettings;
use crate::report::{ReportColumns, ReportWriter};

/// Why a watch cannot start or go on.
#[derive(Debug, thiserror::Error)]
pub enum WatchError {
    /// A cell cannot start or failed.
    #[error(transparent)]
    Cell(#[from] CellError),
    /// The broker cannot be used.
    #[cfg(feature = "mqtt")]
    #[error(transparent)]
    Link(#[from] crate::mqtt::LinkError),
    /// A broker feed, in a build without the `mqtt` feature.
    #[error("cell {cell}: this build of vistr-live has no MQTT (its `mqtt` feature is off)")]
    NoMqtt {
        /// The first broker cell.
        cell: String,
    },
    /// The cells' reports do not have the same columns (their models differ in joints or
    /// in the image channel), so they cannot share one CSV.
    #[error("cell {cell}'s report columns differ from cell {first}'s; give them separate watches or --out files")]
    Columns {
        /// The first cell.
        first: String,
        /// The one that differs.
        cell: String,
    },
    /// The report file cannot be used.
    #[error("{path}: {reason}")]
    Out {
        /// The report file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// How each cell ended.
#[derive(Clone, Debug, PartialEq)]
pub struct CellOutcome {
    /// The cell.
    pub cell: String,
    /// Its counts (resumed ones included).
    pub counts: CellCounts,
    /// Whether its feed ended (`false`: stopped).
    pub ended: bool,
}

/// What the watch has to say as it runs: a feed line or message refused, the broker going
/// away and coming back.
pub type WatchLog = Arc<dyn Fn(&str) + Send + Sync>;

/// Starts every cell of `config` (connecting to the broker first when cells use one), then
/// runs them until their feeds end or `stop` is set. `log` hears of each refused feed line
/// or message and of the broker's troubles.
///
/// # Errors
/// A cell that cannot start or a broker that does not answer (nothing runs then), cells
/// whose report columns differ, an unusable report file, or a cell failing while it runs
/// (the others are stopped and checkpointed first).
pub fn watch(
    config: &WatchConfig,
    follow: FollowSettings,
    stop: &AtomicBool,
    log: WatchLog,
) -> Result<Vec<CellOutcome>, WatchError> {
    let (link, mut attachments) = connect(config, &log)?;
    let mut cells = config
        .cells
        .iter()
        .map(|c| Cell::start(c, follow, attachments.remove(&c.id)))
        .collect::<Result<Vec<_>, _>>()?;
    let count = cells.len();
    for (index, cell) in cells.iter_mut().enumerate() {
        cell.stagger_checkpoints(index, count);
    }
    let refused = |cell: &str, what: &str| log(&format!("cell {cell}: refused {what}"));
    let refused = &refused;
    let columns = cells[0].columns().clone();
    if let Some(other) = cells.iter().find(|c| c.columns() != &columns) {
        return Err(WatchError::Columns { first: cells[0].id().to_string(), cell: other.id().to_string() });
    }
    let out = Mutex::new(open_report(&config.out, &columns)?);
    // A failing cell stops the others, which checkpoint where they are.
    let failed = AtomicBool::new(false);
    let should_stop = || stop.load(Ordering::SeqCst) || failed.load(Ordering::SeqCst);
    let results: Vec<Result<bool, CellError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = cells
            .iter_mut()
            .map(|cell| {
                let (out, should_stop, failed) = (&out, &should_stop, &failed);
                scope.spawn(move || {
                    let result = cell.run(out, should_stop, refused);
                    if result.is_err() {
                        failed.store(true, Ordering::SeqCst);
                    }
                    result
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("a cell's thread panicked")).collect()
    });
    if let Some(link) = link {
        link.stop();
    }
    let mut outcomes = Vec::with_capacity(cells.len());
    for (cell, result) in cells.iter().zip(results) {
        outcomes.push(CellOutcome { cell: cell.id().to_string(), counts: cell.counts(), ended: result? });
    }
    Ok(outcomes)
}

#[cfg(feature = "mqtt")]
type Link = crate::mqtt::Link;
#[cfg(not(feature = "mqtt"))]
type Link = NoLink;

/// Stands for the link in a build without MQTT.
#[cfg(not(feature = "mqtt"))]
pub struct NoLink;

#[cfg(not(feature = "mqtt"))]
impl NoLink {
    fn stop(self) {}
}

/// Connects to the broker of the config's broker cells, if it has any: the link and each
/// broker cell's attachment.
fn connect(
    config: &WatchConfig,
    log: &WatchLog,
) -> Result<(Option<Link>, HashMap<String, BrokerAttachment>), WatchError> {
    let broker_cells: Vec<_> = config.cells.iter().filter(|c| matches!(c.feed, FeedSpec::Mqtt(_))).collect();
    let Some(first) = broker_cells.first() else {
        return Ok((None, HashMap::new()));
    };
    #[cfg(feature = "mqtt")]
    {
        let FeedSpec::Mqtt(broker) = &first.feed else { unreachable!("a broker cell") };
        let cells: Vec<crate::mqtt::LinkCell> = broker_cells
            .iter()
            .map(|c| crate::mqtt::LinkCell { id: c.id.clone(), journal: crate::cell::journal_dir(&c.checkpoint) })
            .collect();
        let (link, links) = crate::mqtt::Link::start(broker, &config.mqtt, &config.client_id, &cells, Arc::clone(log))?;
        let publisher = link.publisher();
        let attachments = links
            .into_iter()
            .map(|(id, link)| {
                let publisher = Arc::clone(&publisher) as Arc<dyn crate::outputs::Publish>;
                (id, BrokerAttachment { link, publisher })
            })
            .collect();
        Ok((Some(link), attachments))
    }
    #[cfg(not(feature = "mqtt"))]
    {
        let _ = log;
        Err(WatchError::NoMqtt { cell: first.id.clone() })
    }
}

/// The report's writer: standard output for `-`, else the file opened for appending, a
/// last row cut short removed, the header written when the file is empty and checked when
/// it is not.
fn open_report(path: &Path, columns: &ReportColumns) -> Result<ReportWriter<Box<dyn Write + Send>>, WatchError> {
    let error = |reason: String| WatchError::Out { path: path.to_path_buf(), reason };
    if path == Path::new("-") {
        let out: Box<dyn Write + Send> = Box::new(std::io::stdout());
        return ReportWriter::new(out, columns, true).map_err(|e| error(e.to_string()));
    }
    if let Some(folder) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(folder).map_err(|e| error(format!("cannot create {}: {e}", folder.display())))?;
    }
    let mut file = OpenOptions::new()
        .read(true)
        .append(true)
        .create(true)
        .open(path)
        .map_err(|e| error(format!("cannot open: {e}")))?;
    let header = columns.header().join(",");
    let complete = complete_length(&mut file).map_err(|e| error(e.to_string()))?;
    if complete > 0 {
        file.rewind().map_err(|e| error(e.to_string()))?;
        let mut first = String::new();
        std::io::BufReader::new(&file).read_line(&mut first).map_err(|e| error(e.to_string()))?;
        if first.trim_end() != header {
            return Err(error(format!(
                "it holds another report (its header is `{}`); give another --out",
                first.trim_end()
            )));
        }
    }
    file.set_len(complete).map_err(|e| error(format!("cannot cut its unfinished last row: {e}")))?;
    let out: Box<dyn Write + Send> = Box::new(file);
    ReportWriter::new(out, columns, complete == 0).map_err(|e| error(e.to_string()))
}

/// The length of the file up to and including its last newline, read from its end (a
/// report grows for months; only its tail is read).
fn complete_length(file: &mut std::fs::File) -> std::io::Result<u64> {
    use std::io::{Read, SeekFrom};
    const CHUNK: u64 = 64 * 1024;
    let mut end = file.seek(SeekFrom::End(0))?;
    let mut chunk = vec![0u8; CHUNK as usize];
    while end > 0 {
        let start = end.saturating_sub(CHUNK);
        let part = &mut chunk[..(end - start) as usize];
        file.seek(SeekFrom::Start(start))?;
        file.read_exact(part)?;
        if let Some(k) = part.iter().rposition(|&b| b == b'\n') {
            return Ok(start + k as u64 + 1);
        }
        end = start;
    }
    Ok(0)
}
