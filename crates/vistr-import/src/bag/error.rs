//! What can go wrong reading a bag. Every message starts with the path of the file at fault
//! (the `metadata.yaml`, a storage file as the metadata lists it, or the bag), then says what.

use std::path::PathBuf;

use crate::ros::RosError;

/// An error reading a rosbag2 bag.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// The operating system refused a read (absent file, permissions, disk).
    #[error("{}: {what}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done, such as `cannot open`.
        what: &'static str,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A folder without `metadata.yaml`.
    #[error(
        "{}: not a rosbag2 bag: the folder has no metadata.yaml (open one of its storage files \
         directly, or recreate the metadata with `ros2 bag reindex`)",
        path.display()
    )]
    NoMetadata {
        /// The folder.
        path: PathBuf,
    },
    /// `metadata.yaml` (or the metadata embedded in a storage file) does not parse.
    #[error("{}: malformed rosbag2 metadata: {detail}", path.display())]
    Metadata {
        /// The file holding the metadata.
        path: PathBuf,
        /// What the YAML parser said.
        detail: String,
    },
    /// A storage plugin other than `mcap` and `sqlite3`, or a file that is neither.
    #[error("{}: unknown storage {storage:?}: vistr reads rosbag2's mcap and sqlite3 storage", path.display())]
    UnknownStorage {
        /// The metadata or the file.
        path: PathBuf,
        /// The storage identifier or what the file looks like.
        storage: String,
    },
    /// A compression mode or format other than zstd per file or per message.
    #[error(
        "{}: unsupported compression {detail}: vistr reads zstd compression per file or per message",
        path.display()
    )]
    UnsupportedCompression {
        /// The metadata.
        path: PathBuf,
        /// The mode and format found.
        detail: String,
    },
    /// `metadata.yaml` lists a storage file that is not there.
    #[error("{}: storage file listed in {} is absent", path.display(), metadata.display())]
    MissingFile {
        /// The absent file.
        path: PathBuf,
        /// The metadata listing it.
        metadata: PathBuf,
    },
    /// A storage file that is cut short or damaged.
    #[error("{}: truncated or corrupt {storage} file: {detail}", path.display())]
    Corrupt {
        /// The storage file (the compressed one, for per-file compression).
        path: PathBuf,
        /// `mcap`, `sqlite3` or `zstd`.
        storage: &'static str,
        /// What was found.
        detail: String,
    },
    /// A topic that is not in the bag.
    #[error("{}: no topic {topic:?} in this bag; its topics are: {}", path.display(), list(present))]
    TopicMissing {
        /// The bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics present, with their types.
        present: Vec<String>,
    },
    /// A topic serialized in another format than CDR.
    #[error(
        "{}: topic {topic} is serialized as {format:?}: vistr reads cdr only",
        path.display()
    )]
    UnsupportedSerialization {
        /// The bag, or the storage file whose channel says so.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its serialization format.
        format: String,
    },
    /// Messages of one storage file that do not come in log-time order although they should.
    #[error(
        "{}: messages out of log-time order: {detail}",
        path.display()
    )]
    OutOfOrder {
        /// The storage file.
        path: PathBuf,
        /// Which times.
        detail: String,
    },
    /// One message whose per-message compression does not undo.
    #[error(
        "{}: topic {topic}, message {sequence} (log time {log_time_ns} ns): {detail}",
        path.display()
    )]
    Message {
        /// The storage file it came from.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its 0-based position within its topic.
        sequence: u64,
        /// Its log time.
        log_time_ns: u64,
        /// What is wrong.
        detail: String,
    },
    /// A message whose CDR does not decode as the type asked for.
    #[error(
        "{}: topic {topic}, message {sequence} (log time {log_time_ns} ns): cannot decode as {type_name}: {source}",
        path.display()
    )]
    Decode {
        /// The storage file it came from.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its 0-based position within its topic.
        sequence: u64,
        /// Its log time.
        log_time_ns: u64,
        /// The Rust type asked for.
        type_name: &'static str,
        /// What the decoder said (boxed: it keeps every `Result<_, BagError>` small).
        #[source]
        source: Box<RosError>,
    },
}

fn list(present: &[String]) -> String {
    if present.is_empty() { "none".into() } else { present.join(", ") }
}
