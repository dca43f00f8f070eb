//! MCAP storage files (rosbag2's default since Iron), read with the `mcap` crate.
//!
//! A finished MCAP ends with a summary: its channels, per-channel message counts and an index of
//! its chunks. Messages are read through that index in log-time order, one chunk decompressed at a
//! time (zstd or lz4), so memory stays at a chunk or two whatever the file's size. A file cut short
//! (a recorder that crashed) has no footer and is refused; `ros2 bag reindex` or
//! `mcap recover` repairs it. A file written without chunks is read linearly and must then be in
//! log-time order.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader};
use mcap::{McapError, Summary};

use super::{BagError, FileContents, RawMessage, Stream, Topic};

/// The file's first bytes.
pub(crate) const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// What the file's summary says: topics with their types and counts, and the rosbag2 metadata
/// that rosbag2 (and rosbags) embed as the metadata record `rosbag2`.
pub(crate) fn inspect(name: &Path, real: &Path) -> Result<FileContents, BagError> {
    let mut file = open(name, real)?;
    let summary = read_summary(name, &mut file)?;
    let mut topics: Vec<Topic> = Vec::new();
    let mut ids: Vec<_> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
    for id in ids {
        let channel = &summary.channels[&id];
        let count = counts.map(|c| c.get(&id).copied().unwrap_or(0));
        // Several channels may share a topic (one per publisher in some recorders): one topic.
        if let Some(t) = topics.iter_mut().find(|t| t.name == channel.topic) {
            t.message_count = t.message_count.zip(count).map(|(a, b)| a + b);
            continue;
        }
        topics.push(Topic {
            name: channel.topic.clone(),
            type_name: channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
            serialization_format: channel.message_encoding.clone(),
            message_count: count,
        });
    }
    let embedded_metadata = embedded_metadata(name, &mut file, &summary)?;
    Ok(FileContents { topics, embedded_metadata })
}

/// Checks that the file is a complete MCAP: its footer and summary read.
pub(crate) fn check(name: &Path, real: &Path) -> Result<(), BagError> {
    read_summary(name, &mut open(name, real)?).map(|_| ())
}

/// The messages of `topics` in log-time order.
pub(crate) fn stream(name: &Path, real: &Path, topics: &[Arc<str>]) -> Result<Stream, BagError> {
    let mut file = open(name, real)?;
    let summary = read_summary(name, &mut file)?;
    let mut wanted: BTreeMap<u16, Arc<str>> = BTreeMap::new();
    for (id, channel) in &summary.channels {
        if let Some(t) = topics.iter().find(|t| ***t == *channel.topic) {
            if channel.message_encoding != "cdr" {
                return Err(BagError::UnsupportedSerialization {
                    path: name.to_path_buf(),
                    topic: channel.topic.clone(),
                    format: channel.message_encoding.clone(),
                });
            }
            wanted.insert(*id, t.clone());
        }
    }
    let has_messages = summary.stats.as_ref().is_none_or(|s| s.message_count > 0);
    if summary.chunk_indexes.is_empty() && has_messages {
        return Ok(Box::new(Linear::new(name, file, wanted)?));
    }
    let options =
        IndexedReaderOptions::new().include_topics(wanted.values().map(|t| t.to_string()).collect::<Vec<_>>());
    let reader = IndexedReader::new_with_options(&summary, options)
        .map_err(|e| corrupt(name, format!("its chunk index is unusable: {e}")))?;
    Ok(Box::new(Indexed { name: name.to_path_buf(), file, reader, buffer: Vec::new(), wanted }))
}

fn open(name: &Path, real: &Path) -> Result<File, BagError> {
    File::open(real).map_err(|source| BagError::Io { path: name.to_path_buf(), what: "cannot open", source })
}

fn corrupt(name: &Path, detail: String) -> BagError {
    BagError::Corrupt { path: name.to_path_buf(), storage: "mcap", detail }
}

fn io(name: &Path, source: std::io::Error) -> BagError {
    BagError::Io { path: name.to_path_buf(), what: "cannot read", source }
}

fn mcap_error(name: &Path, e: McapError) -> BagError {
    match e {
        McapError::Io(source) => io(name, source),
        e => corrupt(name, e.to_string()),
    }
}

/// Reads the footer and the summary section; refuses a file without them.
fn read_summary(name: &Path, file: &mut File) -> Result<Summary, BagError> {
    let mut magic = [0u8; 8];
    let n = file.read(&mut magic).map_err(|e| io(name, e))?;
    if magic[..n] != MAGIC[..n.min(MAGIC.len())] || n < MAGIC.len() {
        return Err(corrupt(name, "it does not start with the MCAP magic".into()));
    }
    let mut reader = SummaryReader::new();
    while let Some(event) = reader.next_event() {
        match event {
            Ok(SummaryReadEvent::ReadRequest(need)) => {
                let read = file.read(reader.insert(need)).map_err(|e| io(name, e))?;
                reader.notify_read(read);
            }
            Ok(SummaryReadEvent::SeekRequest(to)) => {
                let pos = file.seek(to).map_err(|e| io(name, e))?;
                reader.notify_seeked(pos);
            }
            Err(e) => {
                return Err(corrupt(
                    name,
                    format!(
                        "no valid footer or summary ({e}): the recording was probably cut short; \
                         `ros2 bag reindex` or `mcap recover` can rebuild it"
                    ),
                ));
            }
        }
    }
    match reader.finish() {
        Some(summary) => Ok(summary),
        // A complete file whose writer left the summary out: scan the messages instead.
        None => scan_summary(name, file),
    }
}

/// A summary built by reading the whole file, for MCAP files written without one.
fn scan_summary(name: &Path, file: &mut File) -> Result<Summary, BagError> {
    file.seek(SeekFrom::Start(0)).map_err(|e| io(name, e))?;
    let mut summary = Summary::default();
    let mut stats = mcap::records::Statistics::default();
    for message in mcap::io::MessageReader::new(BufReader::new(&mut *file)) {
        let message = message.map_err(|e| mcap_error(name, e))?;
        let id = message.channel.id;
        summary.channels.entry(id).or_insert_with(|| message.channel.clone());
        *stats.channel_message_counts.entry(id).or_insert(0) += 1;
        stats.message_count += 1;
    }
    summary.stats = Some(stats);
    Ok(summary)
}

/// The YAML of the metadata record `rosbag2`, key `serialized_metadata`, if the file has one.
fn embedded_metadata(name: &Path, file: &mut File, summary: &Summary) -> Result<Option<String>, BagError> {
    let Some(index) = summary.metadata_indexes.iter().find(|m| m.name == "rosbag2") else {
        return Ok(None);
    };
    // The index's length covers the opcode (1 byte) and the record length (8 bytes).
    let len = usize::try_from(index.length)
        .ok()
        .filter(|&l| l > 9 && l < (64 << 20))
        .ok_or_else(|| corrupt(name, format!("metadata record of {} bytes", index.length)))?;
    let mut record = vec![0u8; len];
    file.seek(SeekFrom::Start(index.offset)).and_then(|_| file.read_exact(&mut record)).map_err(|e| io(name, e))?;
    match mcap::parse_record(record[0], &record[9..]) {
        Ok(mcap::records::Record::Metadata(m)) => Ok(m.metadata.get("serialized_metadata").cloned()),
        Ok(_) => Err(corrupt(name, "the metadata index points at another record".into())),
        Err(e) => Err(mcap_error(name, e)),
    }
}

/// Log-time order through the chunk index.
struct Indexed {
    name: PathBuf,
    file: File,
    reader: IndexedReader,
    buffer: Vec<u8>,
    wanted: BTreeMap<u16, Arc<str>>,
}

impl Iterator for Indexed {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.reader.next_event()? {
                Ok(IndexedReadEvent::ReadChunkRequest { offset, length }) => {
                    self.buffer.resize(length, 0);
                    let read =
                        self.file.seek(SeekFrom::Start(offset)).and_then(|_| self.file.read_exact(&mut self.buffer));
                    if let Err(e) = read {
                        return Some(Err(corrupt(
                            &self.name,
                            format!("chunk at byte {offset} ({length} bytes) cannot be read: {e}"),
                        )));
                    }
                    if let Err(e) = self.reader.insert_chunk_record_data(offset, &self.buffer) {
                        return Some(Err(corrupt(&self.name, format!("chunk at byte {offset}: {e}"))));
                    }
                }
                Ok(IndexedReadEvent::Message { header, data }) => {
                    // The reader filters by topic, so an unknown channel means a broken index.
                    let Some(topic) = self.wanted.get(&header.channel_id) else {
                        continue;
                    };
                    return Some(Ok(RawMessage {
                        topic: topic.clone(),
                        log_time_ns: header.log_time,
                        data: data.to_vec(),
                    }));
                }
                Err(e) => return Some(Err(mcap_error(&self.name, e))),
            }
        }
    }
}

/// File order, for a file without a chunk index; checked to be log-time order.
struct Linear {
    name: PathBuf,
    reader: mcap::io::MessageReader<BufReader<File>>,
    wanted: BTreeMap<u16, Arc<str>>,
    last: u64,
}

impl Linear {
    fn new(name: &Path, mut file: File, wanted: BTreeMap<u16, Arc<str>>) -> Result<Linear, BagError> {
        file.seek(SeekFrom::Start(0)).map_err(|e| io(name, e))?;
        Ok(Linear {
            name: name.to_path_buf(),
            reader: mcap::io::MessageReader::new(BufReader::new(file)),
            wanted,
            last: 0,
        })
    }
}

impl Iterator for Linear {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let message = match self.reader.next()? {
                Ok(m) => m,
                Err(e) => return Some(Err(mcap_error(&self.name, e))),
            };
            let Some(topic) = self.wanted.get(&message.channel.id) else {
                continue;
            };
            if message.log_time < self.last {
                return Some(Err(BagError::OutOfOrder {
                    path: self.name.clone(),
                    detail: format!(
                        "a message at {} ns follows one at {} ns in a file without a chunk index",
                        message.log_time, self.last
                    ),
                }));
            }
            self.last = message.log_time;
            return Some(Ok(RawMessage {
                topic: topic.clone(),
                log_time_ns: message.log_time,
                data: message.data.into_owned(),
            }));
        }
    }
}
