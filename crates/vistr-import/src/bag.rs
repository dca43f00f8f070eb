//! rosbag2 recordings: a bag folder or a single storage file, read message by message.
//!
//! A rosbag2 bag is a folder with a `metadata.yaml` and one or more storage files (MCAP, the
//! default since Iron, or sqlite3 `.db3` before), possibly compressed with zstd per file
//! (`*.mcap.zstd`, `*.db3.zstd`) or per message. [`Bag::open`] reads what the bag holds
//! (topics, types, counts) without reading its messages; [`Bag::messages`] streams the messages
//! of some topics in log-time order across all the files, each one decompressed, as serialized
//! CDR to decode with [`BagMessage::decode`] and the types of [`crate::ros`].
//!
//! Memory stays bounded: an MCAP file is read a chunk at a time, a sqlite3 file a message at a
//! time, and a per-file compressed storage file is decompressed to a temporary file while it is
//! read (one at a time for a split bag whose metadata gives the files' starting times).
//!
//! ```no_run
//! use vistr_import::bag::Bag;
//! use vistr_import::ros::{self, JointState};
//!
//! # fn main() -> Result<(), vistr_import::bag::BagError> {
//! let bag = Bag::open("recording/".as_ref())?;
//! assert_eq!(bag.topic("/joint_states")?.type_name, ros::JOINT_STATE);
//! for message in bag.messages(&["/joint_states"])? {
//!     let message = message?;
//!     let state: JointState = message.decode()?;
//!     println!("{} {:?}", state.header.stamp.as_ns(), state.position);
//! }
//! # Ok(())
//! # }
//! ```

mod error;
mod mcap_storage;
mod merge;
mod metadata;
mod sqlite_storage;

use std::fmt;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::DeserializeOwned;
use tempfile::TempPath;

pub use error::BagError;
use metadata::BagInfo;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic {
    /// The topic's name, such as `/joint_states`.
    pub name: String,
    /// Its message type, such as `sensor_msgs/msg/JointState`.
    pub type_name: String,
    /// How its messages are serialized: `cdr` for ROS 2.
    pub serialization_format: String,
    /// How many messages it has, if the metadata or the file says.
    pub message_count: Option<u64>,
}

/// One message read from a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    /// Its topic.
    pub topic: String,
    /// When the recorder received it (not the header stamp), in ns since the epoch.
    pub log_time_ns: u64,
    /// The serialized CDR message, encapsulation header included, decompressed.
    pub data: Vec<u8>,
    /// The storage file it came from (the compressed one for per-file compression).
    pub file: PathBuf,
    /// Its 0-based position within its topic, in the order read.
    pub sequence: u64,
}

impl BagMessage {
    /// Decodes the message as `T` (one of the types of [`crate::ros`]).
    ///
    /// # Errors
    /// [`BagError::Decode`], naming the file, topic, position and log time, when the CDR does not
    /// decode as `T`.
    pub fn decode<T: DeserializeOwned>(&self) -> Result<T, BagError> {
        crate::ros::decode(&self.data).map_err(|source| BagError::Decode {
            path: self.file.clone(),
            topic: self.topic.clone(),
            sequence: self.sequence,
            log_time_ns: self.log_time_ns,
            type_name: short_type_name::<T>(),
            source: Box::new(source),
        })
    }
}

fn short_type_name<T>() -> &'static str {
    let full = std::any::type_name::<T>();
    full.rsplit("::").next().unwrap_or(full)
}

/// The storage plugin of a bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// MCAP (`.mcap`), rosbag2's default since Iron.
    Mcap,
    /// sqlite3 (`.db3`), rosbag2's default up to Humble.
    Sqlite3,
}

impl fmt::Display for Storage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Storage::Mcap => "mcap",
            Storage::Sqlite3 => "sqlite3",
        })
    }
}

/// rosbag2's own compression (always zstd); MCAP's chunk compression is separate and inside the
/// files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Not compressed by rosbag2.
    None,
    /// Each storage file is compressed whole (`*.mcap.zstd`, `*.db3.zstd`).
    File,
    /// Each message's data is compressed.
    Message,
}

impl fmt::Display for Compression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Compression::None => "none",
            Compression::File => "zstd per file",
            Compression::Message => "zstd per message",
        })
    }
}

/// A rosbag2 bag opened for reading.
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    storage: Storage,
    compression: Compression,
    /// A single file without embedded metadata may still hold zstd-compressed messages: then
    /// each message is checked for the zstd magic (a CDR header never starts with it).
    sniff_messages: bool,
    files: Vec<StorageFile>,
    topics: Vec<Topic>,
}

#[derive(Debug)]
struct StorageFile {
    /// As the bag lists it: what errors name.
    path: PathBuf,
    /// zstd-compressed whole.
    compressed: bool,
    start_ns: Option<u64>,
    /// Already decompressed (a single compressed file is decompressed by `open`).
    decompressed: Option<Arc<TempPath>>,
}

/// What a storage file says about itself.
pub(crate) struct FileContents {
    pub topics: Vec<Topic>,
    pub embedded_metadata: Option<String>,
}

/// A message as a storage file holds it.
#[derive(Debug)]
pub(crate) struct RawMessage {
    pub topic: Arc<str>,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// One storage file's messages of the wanted topics, in log-time order.
pub(crate) type Stream = Box<dyn Iterator<Item = Result<RawMessage, BagError>> + Send>;

const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

impl Bag {
    /// Opens a rosbag2 folder (metadata.yaml and its storage files), or a single `.mcap` or
    /// `.db3` file (the file says what it holds), or a single per-file compressed `.mcap.zstd` /
    /// `.db3.zstd` (decompressed to a temporary file that lives as long as the `Bag`).
    ///
    /// A folder's topics and counts come from its metadata; its storage files are checked to
    /// exist and, unless compressed whole, to be complete (an MCAP's footer and summary, a
    /// sqlite3 file's length against its header). A single file is read far enough to list its topics (an MCAP's summary; a sqlite3
    /// file's topics table and a count of its messages).
    ///
    /// # Errors
    /// A folder without metadata.yaml, malformed metadata, an unknown storage plugin, a
    /// compression other than zstd per file or per message, a listed storage file that is absent,
    /// a storage file that is truncated or corrupt; each names the file.
    pub fn open(path: &Path) -> Result<Bag, BagError> {
        let meta = std::fs::metadata(path).map_err(|source| BagError::Io {
            path: path.to_path_buf(),
            what: "cannot open",
            source,
        })?;
        if meta.is_dir() { Self::open_folder(path) } else { Self::open_file(path) }
    }

    fn open_folder(folder: &Path) -> Result<Bag, BagError> {
        let meta_path = folder.join("metadata.yaml");
        let text = match std::fs::read_to_string(&meta_path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(BagError::NoMetadata { path: folder.to_path_buf() });
            }
            Err(source) => {
                return Err(BagError::Io { path: meta_path, what: "cannot read", source });
            }
        };
        let info =
            BagInfo::parse(&text).map_err(|e| BagError::Metadata { path: meta_path.clone(), detail: e.to_string() })?;
        let storage = match info.storage_identifier.as_str() {
            "mcap" => Storage::Mcap,
            "sqlite3" => Storage::Sqlite3,
            other => {
                return Err(BagError::UnknownStorage { path: meta_path, storage: other.to_string() });
            }
        };
        let compression = compression(&info, &meta_path)?;
        if info.relative_file_paths.is_empty() {
            return Err(BagError::Metadata {
                path: meta_path,
                detail: "relative_file_paths lists no storage file".into(),
            });
        }
        let mut files = Vec::new();
        for rel in &info.relative_file_paths {
            let mut path = folder.join(rel);
            // rosbag2 before Galactic wrote paths that start with the bag folder's own name.
            if !path.exists()
                && let Some(parent) = folder.parent()
                && parent.join(rel).exists()
            {
                path = parent.join(rel);
            }
            if !path.is_file() {
                return Err(BagError::MissingFile { path, metadata: meta_path });
            }
            // An uncompressed file is checked now, cheaply (a sqlite3 header, an MCAP footer and
            // summary), so a truncated one is refused before anything is read.
            if compression != Compression::File {
                match storage {
                    Storage::Mcap => mcap_storage::check(&path, &path)?,
                    Storage::Sqlite3 => sqlite_storage::check(&path, &path)?,
                }
            }
            files.push(StorageFile {
                path,
                compressed: compression == Compression::File,
                start_ns: info.file_start_ns(rel),
                decompressed: None,
            });
        }
        let topics = info
            .topics_with_message_count
            .iter()
            .map(|t| Topic {
                name: t.topic_metadata.name.clone(),
                type_name: t.topic_metadata.type_name.clone(),
                serialization_format: t.topic_metadata.serialization_format.clone(),
                message_count: t.message_count,
            })
            .collect();
        Ok(Bag { path: folder.to_path_buf(), storage, compression, sniff_messages: false, files, topics })
    }

    fn open_file(path: &Path) -> Result<Bag, BagError> {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let compressed = name.ends_with(".zstd");
        let decompressed = if compressed { Some(Arc::new(decompress_file(path)?)) } else { None };
        let real: &Path = decompressed.as_deref().map_or(path, |t| t.as_ref());
        let storage = sniff_storage(path, real)?;
        let contents = match storage {
            Storage::Mcap => mcap_storage::inspect(path, real)?,
            Storage::Sqlite3 => sqlite_storage::inspect(path, real)?,
        };
        // rosbag2 (and rosbags) embed the bag's metadata: it says whether messages are
        // compressed. Without it, messages are checked one by one.
        let (compression, sniff_messages) = match &contents.embedded_metadata {
            Some(text) => {
                let info = BagInfo::parse(text).map_err(|e| BagError::Metadata {
                    path: path.to_path_buf(),
                    detail: format!("in its embedded rosbag2 metadata: {e}"),
                })?;
                match compression(&info, path)? {
                    Compression::Message => (Compression::Message, false),
                    _ => (Compression::None, false),
                }
            }
            None => (Compression::None, true),
        };
        Ok(Bag {
            path: path.to_path_buf(),
            storage,
            compression: if compressed { Compression::File } else { compression },
            sniff_messages,
            files: vec![StorageFile { path: path.to_path_buf(), compressed, start_ns: None, decompressed }],
            topics: contents.topics,
        })
    }

    /// The folder or file opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The storage plugin.
    pub fn storage(&self) -> Storage {
        self.storage
    }

    /// rosbag2's compression of the bag.
    pub fn compression(&self) -> Compression {
        self.compression
    }

    /// The storage files, as listed (the compressed ones for per-file compression).
    pub fn files(&self) -> impl Iterator<Item = &Path> {
        self.files.iter().map(|f| f.path.as_path())
    }

    /// Every topic with its type, in the order the bag lists them.
    pub fn topics(&self) -> &[Topic] {
        &self.topics
    }

    /// The topic named `name`.
    ///
    /// # Errors
    /// [`BagError::TopicMissing`], naming the bag and listing the topics present.
    pub fn topic(&self, name: &str) -> Result<&Topic, BagError> {
        self.topics.iter().find(|t| t.name == name).ok_or_else(|| BagError::TopicMissing {
            path: self.path.clone(),
            topic: name.to_string(),
            present: self.topics.iter().map(|t| format!("{} ({})", t.name, t.type_name)).collect(),
        })
    }

    /// The messages of `topics` (all topics if empty), in log-time order across all storage
    /// files (ties in file order, then storage order), each decompressed.
    ///
    /// Storage files are opened as the iteration reaches them; an error ends the iteration.
    ///
    /// # Errors
    /// Up front: [`BagError::TopicMissing`] for a topic not in the bag,
    /// [`BagError::UnsupportedSerialization`] for one not in CDR. While iterating: a storage
    /// file that is truncated or corrupt, a message whose compression does not undo.
    pub fn messages<'a>(
        &'a self,
        topics: &[&str],
    ) -> Result<impl Iterator<Item = Result<BagMessage, BagError>> + 'a, BagError> {
        let wanted: Vec<&Topic> = if topics.is_empty() {
            self.topics.iter().collect()
        } else {
            topics.iter().map(|t| self.topic(t)).collect::<Result<_, _>>()?
        };
        for t in &wanted {
            if t.serialization_format != "cdr" {
                return Err(BagError::UnsupportedSerialization {
                    path: self.path.clone(),
                    topic: t.name.clone(),
                    format: t.serialization_format.clone(),
                });
            }
        }
        let names: Arc<[Arc<str>]> = wanted.iter().map(|t| Arc::from(t.name.as_str())).collect();
        let pending = self
            .files
            .iter()
            .enumerate()
            .map(|(order, file)| {
                let names = names.clone();
                merge::Pending {
                    path: file.path.clone(),
                    order,
                    start_ns: file.start_ns,
                    open: Box::new(move || self.open_stream(file, &names)),
                }
            })
            .collect();
        let mut sequences: Vec<(Arc<str>, u64)> = names.iter().map(|n| (n.clone(), 0)).collect();
        let mut failed = false;
        let message_compressed = self.compression == Compression::Message;
        let sniff = self.sniff_messages;
        Ok(merge::Merge::new(pending).map_while(move |item| {
            if failed {
                return None;
            }
            let result = item.and_then(|merged| {
                let m = merged.message;
                let slot = sequences.iter_mut().find(|(n, _)| *n == m.topic).expect("streams yield wanted topics only");
                let sequence = slot.1;
                slot.1 += 1;
                let data = if message_compressed || (sniff && m.data.starts_with(&ZSTD_MAGIC)) {
                    zstd::stream::decode_all(m.data.as_slice()).map_err(|e| BagError::Message {
                        path: merged.path.clone(),
                        topic: m.topic.to_string(),
                        sequence,
                        log_time_ns: m.log_time_ns,
                        detail: format!("its zstd compression does not undo: {e}"),
                    })?
                } else {
                    m.data
                };
                Ok(BagMessage {
                    topic: m.topic.to_string(),
                    log_time_ns: m.log_time_ns,
                    data,
                    file: merged.path,
                    sequence,
                })
            });
            failed = result.is_err();
            Some(result)
        }))
    }

    fn open_stream(&self, file: &StorageFile, names: &[Arc<str>]) -> Result<Stream, BagError> {
        let temp = match (&file.decompressed, file.compressed) {
            (Some(t), _) => Some(t.clone()),
            (None, true) => Some(Arc::new(decompress_file(&file.path)?)),
            (None, false) => None,
        };
        let real: &Path = temp.as_deref().map_or(&file.path, |t| t.as_ref());
        let inner = match self.storage {
            Storage::Mcap => mcap_storage::stream(&file.path, real, names)?,
            Storage::Sqlite3 => sqlite_storage::stream(&file.path, real, names)?,
        };
        Ok(Box::new(KeepTemp { inner, _temp: temp }))
    }
}

/// A stream that holds its decompressed temporary file until it is dropped.
struct KeepTemp {
    // Dropped first: the reader closes the file before the temporary path is removed.
    inner: Stream,
    _temp: Option<Arc<TempPath>>,
}

impl Iterator for KeepTemp {
    type Item = Result<RawMessage, BagError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.inner.next()
    }
}

/// The compression mode and format the metadata gives, refusing anything but zstd.
fn compression(info: &BagInfo, meta_path: &Path) -> Result<Compression, BagError> {
    let mode = match info.compression_mode.to_ascii_lowercase().as_str() {
        "" | "none" => Compression::None,
        "file" => Compression::File,
        "message" => Compression::Message,
        _ => {
            return Err(BagError::UnsupportedCompression {
                path: meta_path.to_path_buf(),
                detail: format!("mode {:?}", info.compression_mode),
            });
        }
    };
    let format = info.compression_format.to_ascii_lowercase();
    if mode != Compression::None && format != "zstd" {
        return Err(BagError::UnsupportedCompression {
            path: meta_path.to_path_buf(),
            detail: format!("format {:?} (mode {:?})", info.compression_format, info.compression_mode),
        });
    }
    Ok(mode)
}

/// Which storage a single file is: by its first bytes, which also refuses a file that is neither.
fn sniff_storage(name: &Path, real: &Path) -> Result<Storage, BagError> {
    let mut head = [0u8; 16];
    let mut file =
        File::open(real).map_err(|source| BagError::Io { path: name.to_path_buf(), what: "cannot open", source })?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(source) => {
                return Err(BagError::Io { path: name.to_path_buf(), what: "cannot read", source });
            }
        }
    }
    let head = &head[..n];
    if head.starts_with(mcap_storage::MAGIC) {
        Ok(Storage::Mcap)
    } else if head.starts_with(sqlite_storage::MAGIC) {
        Ok(Storage::Sqlite3)
    } else {
        let ext = name.extension().and_then(|e| e.to_str()).unwrap_or("");
        let looks = if n == 0 {
            "an empty file".to_string()
        } else if ext == "mcap" || ext == "db3" {
            format!("a .{ext} file without the {ext} magic bytes")
        } else {
            format!("a file starting with {}", hex(head))
        };
        Err(BagError::UnknownStorage { path: name.to_path_buf(), storage: looks })
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ")
}

/// Decompresses a whole zstd-compressed storage file to a temporary file.
fn decompress_file(path: &Path) -> Result<TempPath, BagError> {
    let input =
        File::open(path).map_err(|source| BagError::Io { path: path.to_path_buf(), what: "cannot open", source })?;
    let mut temp = tempfile::Builder::new().prefix("vistr-bag-").tempfile().map_err(|source| BagError::Io {
        path: std::env::temp_dir(),
        what: "cannot create a temporary file to decompress into",
        source,
    })?;
    zstd::stream::copy_decode(BufReader::new(input), temp.as_file_mut()).map_err(|e| BagError::Corrupt {
        path: path.to_path_buf(),
        storage: "zstd",
        detail: format!("it does not decompress: {e}"),
    })?;
    Ok(temp.into_temp_path())
}
