//! sqlite3 storage files (`.db3`, rosbag2's default up to Humble), read with `rusqlite`.
//!
//! rosbag2's schema: `topics(id, name, type, serialization_format, ..)` and
//! `messages(id, topic_id, timestamp, data)`, newer files also `metadata(.., metadata)` holding
//! the bag's metadata YAML. Messages are read in `(timestamp, id)` order: the ids and times of the
//! wanted messages are listed first (24 bytes a message), then each message's data is fetched by
//! its id, so memory does not grow with the data however large the file.
//!
//! SQLite reads a cut-short file without complaint until it reaches a missing page, so the file's
//! length is checked against the page count in its header first.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rusqlite::{Connection, OpenFlags, OptionalExtension};

use super::{BagError, FileContents, RawMessage, Stream, Topic};

/// The file's first bytes.
pub(crate) const MAGIC: &[u8] = b"SQLite format 3\0";

/// Topics with their types and counts, and the metadata YAML the file embeds (if it does).
pub(crate) fn inspect(name: &Path, real: &Path) -> Result<FileContents, BagError> {
    let conn = open(name, real)?;
    let sql = |e| sql_error(name, e);
    let mut counts: HashMap<i64, u64> = HashMap::new();
    {
        let mut stmt = conn.prepare("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").map_err(sql)?;
        let rows = stmt.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?))).map_err(sql)?;
        for row in rows {
            let (id, n) = row.map_err(sql)?;
            counts.insert(id, u64::try_from(n).unwrap_or(0));
        }
    }
    let mut topics = Vec::new();
    {
        let mut stmt =
            conn.prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id").map_err(sql)?;
        let rows = stmt
            .query_map([], |r| {
                Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?, r.get::<_, String>(3)?))
            })
            .map_err(sql)?;
        for row in rows {
            let (id, topic, type_name, serialization_format) = row.map_err(sql)?;
            topics.push(Topic {
                name: topic,
                type_name,
                serialization_format,
                message_count: Some(counts.get(&id).copied().unwrap_or(0)),
            });
        }
    }
    let has_metadata: bool = conn
        .query_row("SELECT EXISTS(SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'metadata')", [], |r| {
            r.get(0)
        })
        .map_err(sql)?;
    let embedded_metadata = if has_metadata {
        conn.query_row("SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1", [], |r| r.get::<_, String>(0))
            .optional()
            .map_err(sql)?
    } else {
        None
    };
    Ok(FileContents { topics, embedded_metadata })
}

/// The messages of `topics` in log-time order (ties in insertion order).
pub(crate) fn stream(name: &Path, real: &Path, topics: &[Arc<str>]) -> Result<Stream, BagError> {
    let conn = open(name, real)?;
    let sql = |e| sql_error(name, e);
    let mut wanted: HashMap<i64, Arc<str>> = HashMap::new();
    {
        let mut stmt = conn.prepare("SELECT id, name, serialization_format FROM topics").map_err(sql)?;
        let rows = stmt
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?)))
            .map_err(sql)?;
        for row in rows {
            let (id, topic, format) = row.map_err(sql)?;
            if let Some(t) = topics.iter().find(|t| ***t == *topic) {
                if format != "cdr" {
                    return Err(BagError::UnsupportedSerialization { path: name.to_path_buf(), topic, format });
                }
                wanted.insert(id, t.clone());
            }
        }
    }
    let mut index: Vec<(i64, i64, i64)> = Vec::new();
    if !wanted.is_empty() {
        let ids: Vec<String> = wanted.keys().map(|id| id.to_string()).collect();
        // The ids are integers read from the file itself, so formatting them in is safe.
        let query = format!(
            "SELECT id, topic_id, timestamp FROM messages WHERE topic_id IN ({}) \
             ORDER BY timestamp, id",
            ids.join(",")
        );
        let mut stmt = conn.prepare(&query).map_err(sql)?;
        let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))).map_err(sql)?;
        for row in rows {
            index.push(row.map_err(sql)?);
        }
    }
    Ok(Box::new(Messages { name: name.to_path_buf(), conn, wanted, index: index.into_iter() }))
}

struct Messages {
    name: PathBuf,
    conn: Connection,
    wanted: HashMap<i64, Arc<str>>,
    index: std::vec::IntoIter<(i64, i64, i64)>,
}

impl Iterator for Messages {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        let (id, topic_id, timestamp) = self.index.next()?;
        let data = self
            .conn
            .prepare_cached("SELECT data FROM messages WHERE id = ?1")
            .and_then(|mut stmt| stmt.query_row([id], |r| r.get::<_, Vec<u8>>(0)));
        let data = match data {
            Ok(d) => d,
            Err(e) => return Some(Err(sql_error(&self.name, e))),
        };
        let Ok(log_time_ns) = u64::try_from(timestamp) else {
            return Some(Err(BagError::Corrupt {
                path: self.name.clone(),
                storage: "sqlite3",
                detail: format!("message id {id} has a negative timestamp {timestamp}"),
            }));
        };
        Some(Ok(RawMessage { topic: self.wanted[&topic_id].clone(), log_time_ns, data }))
    }
}

fn sql_error(name: &Path, e: rusqlite::Error) -> BagError {
    BagError::Corrupt { path: name.to_path_buf(), storage: "sqlite3", detail: e.to_string() }
}

/// Opens read-only after checking the header against the file's length.
fn open(name: &Path, real: &Path) -> Result<Connection, BagError> {
    check(name, real)?;
    Connection::open_with_flags(real, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
        .map_err(|e| sql_error(name, e))
}

/// Refuses a file shorter than its header says (a copy or a download cut short).
pub(crate) fn check(name: &Path, real: &Path) -> Result<(), BagError> {
    let io = |source| BagError::Io { path: name.to_path_buf(), what: "cannot read", source };
    let mut file = std::fs::File::open(real).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut header = [0u8; 100];
    let corrupt = |detail: String| BagError::Corrupt { path: name.to_path_buf(), storage: "sqlite3", detail };
    if file.read_exact(&mut header).is_err() || &header[..16] != MAGIC {
        return Err(corrupt(format!(
            "{len} bytes without the 100-byte SQLite header: truncated or not a sqlite3 file"
        )));
    }
    let page_size = match u16::from_be_bytes([header[16], header[17]]) {
        1 => 65_536,
        n => u64::from(n),
    };
    let be32 = |at: usize| u32::from_be_bytes([header[at], header[at + 1], header[at + 2], header[at + 3]]);
    // The in-header page count is valid only when the change counter matches "version valid for".
    let pages = u64::from(be32(28));
    if be32(24) == be32(92) && pages > 0 && len < pages * page_size {
        return Err(corrupt(format!(
            "truncated: its header counts {pages} pages of {page_size} bytes ({} bytes) \
             but the file has {len} bytes",
            pages * page_size
        )));
    }
    if page_size > 0 && !len.is_multiple_of(page_size) {
        return Err(corrupt(format!("truncated: {len} bytes is not a whole number of {page_size}-byte pages")));
    }
    Ok(())
}
