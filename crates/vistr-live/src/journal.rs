//! A cell's journal: every message received from the broker, appended before the broker is
//! told it was received, so that a crash loses none.
//!
//! A broker forgets a QoS 1 message once it is acknowledged, but a cell checkpoints once a
//! second. The messages between its last checkpoint and a crash are in the journal; the
//! restarted cell replays them from the checkpoint's [`JournalPos`] and then goes on with
//! the broker's. The journal is a folder of segment files `NNNNNNNNNNNN.seg`; each record is
//! a little-endian u32 payload length, a kind byte (1 mask, 2 reading) and the payload. A
//! writer never appends to a segment it did not start (a crash can leave the last record of
//! a segment cut short: replay stops that segment there, and that message was not
//! acknowledged, so the broker delivers it again). Segments wholly before a checkpoint are
//! deleted once it is written.
//!
//! Records are written with `write(2)`, not synced: they survive the process dying, not the
//! machine losing power.

use std::fs::{File, OpenOptions};
use std::io::{self, BufReader, IoSlice, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::protocol::InputKind;

/// A segment is closed and a new one started past this size.
const SEGMENT_BYTES: u64 = 8 << 20;
/// Bytes before a record's payload.
const RECORD_HEADER: usize = 5;

/// A place in a journal: just after a record.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct JournalPos {
    /// The segment's number.
    pub segment: u64,
    /// Bytes into it.
    pub offset: u64,
}

/// Appends records to a journal folder.
#[derive(Debug)]
pub struct JournalWriter {
    dir: PathBuf,
    segment: u64,
    file: File,
    offset: u64,
}

fn segment_path(dir: &Path, segment: u64) -> PathBuf {
    dir.join(format!("{segment:012}.seg"))
}

/// The segments in `dir`, in order.
fn segments(dir: &Path) -> io::Result<Vec<u64>> {
    let mut found = Vec::new();
    match std::fs::read_dir(dir) {
        Ok(entries) => {
            for entry in entries {
                let name = entry?.file_name();
                let name = name.to_string_lossy();
                if let Some(number) = name.strip_suffix(".seg").and_then(|n| n.parse::<u64>().ok()) {
                    found.push(number);
                }
            }
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    found.sort_unstable();
    Ok(found)
}

impl JournalWriter {
    /// Opens the journal in `dir` (created if needed) on a new segment, after every existing
    /// one.
    ///
    /// # Errors
    /// The folder or segment not being created.
    pub fn open(dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let segment = segments(dir)?.last().map_or(0, |last| last + 1);
        let file = OpenOptions::new().create_new(true).append(true).open(segment_path(dir, segment))?;
        Ok(Self { dir: dir.to_path_buf(), segment, file, offset: 0 })
    }

    /// The segment being written: every earlier one is complete.
    #[must_use]
    pub fn segment(&self) -> u64 {
        self.segment
    }

    /// Appends one message; returns the place just after it.
    ///
    /// # Errors
    /// The write failing.
    pub fn append(&mut self, kind: InputKind, payload: &[u8]) -> io::Result<JournalPos> {
        if self.offset >= SEGMENT_BYTES {
            let segment = self.segment + 1;
            self.file = OpenOptions::new().create_new(true).append(true).open(segment_path(&self.dir, segment))?;
            (self.segment, self.offset) = (segment, 0);
        }
        let length = u32::try_from(payload.len()).map_err(|_| io::Error::other("a message over 4 GiB"))?;
        let mut header = [0u8; RECORD_HEADER];
        header[..4].copy_from_slice(&length.to_le_bytes());
        header[4] = match kind {
            InputKind::Mask => 1,
            InputKind::Reading => 2,
        };
        // One write(2) for the whole record, as a rule (vectored); what a short write
        // leaves is written after it.
        let mut done = self.file.write_vectored(&[IoSlice::new(&header), IoSlice::new(payload)])?;
        if done < RECORD_HEADER {
            self.file.write_all(&header[done..])?;
            done = RECORD_HEADER;
        }
        self.file.write_all(&payload[done - RECORD_HEADER..])?;
        self.offset += (RECORD_HEADER + payload.len()) as u64;
        Ok(JournalPos { segment: self.segment, offset: self.offset })
    }
}

/// The records of `dir` after `from`, in segments before `until` (the segment a writer has
/// opened since): what a restarted cell replays. Each comes with the place just after it.
///
/// # Errors
/// A segment that cannot be read.
pub fn replay(dir: &Path, from: JournalPos, until: u64) -> io::Result<Vec<(InputKind, Vec<u8>, JournalPos)>> {
    let mut records = Vec::new();
    for segment in segments(dir)?.into_iter().filter(|&s| s >= from.segment && s < until) {
        let mut file = BufReader::new(File::open(segment_path(dir, segment))?);
        let mut offset = if segment == from.segment { from.offset } else { 0 };
        file.seek(SeekFrom::Start(offset))?;
        loop {
            let mut header = [0u8; RECORD_HEADER];
            if read_fully(&mut file, &mut header)? < RECORD_HEADER {
                break;
            }
            let length = u32::from_le_bytes(header[..4].try_into().expect("4 bytes")) as usize;
            let kind = match header[4] {
                1 => InputKind::Mask,
                2 => InputKind::Reading,
                _ => break,
            };
            let mut payload = vec![0u8; length];
            if read_fully(&mut file, &mut payload)? < length {
                break;
            }
            offset += (RECORD_HEADER + length) as u64;
            records.push((kind, payload, JournalPos { segment, offset }));
        }
    }
    Ok(records)
}

/// Deletes the segments wholly before `pos`.
///
/// # Errors
/// A segment that cannot be deleted.
pub fn release_before(dir: &Path, pos: JournalPos) -> io::Result<()> {
    for segment in segments(dir)?.into_iter().filter(|&s| s < pos.segment) {
        std::fs::remove_file(segment_path(dir, segment))?;
    }
    Ok(())
}

/// Reads until `buffer` is full or the file ends; returns the bytes read.
fn read_fully(file: &mut impl Read, buffer: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buffer.len() {
        match file.read(&mut buffer[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_after_a_place_replay_in_order_and_a_cut_record_ends_its_segment() {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = JournalWriter::open(dir.path()).unwrap();
        let first = writer.append(InputKind::Mask, b"mask 0").unwrap();
        let second = writer.append(InputKind::Reading, b"reading").unwrap();
        drop(writer);
        // A crash mid-record: a header promising more than was written.
        let mut file = OpenOptions::new().append(true).open(segment_path(dir.path(), 0)).unwrap();
        file.write_all(&[200, 0, 0, 0, 1, 9]).unwrap();
        let mut writer = JournalWriter::open(dir.path()).unwrap();
        assert_eq!(writer.segment(), 1, "a restarted writer starts a new segment");
        let third = writer.append(InputKind::Mask, b"mask 1").unwrap();
        let all = replay(dir.path(), JournalPos::default(), 2).unwrap();
        let got: Vec<(InputKind, &[u8], JournalPos)> = all.iter().map(|(k, p, pos)| (*k, &p[..], *pos)).collect();
        assert_eq!(
            got,
            [
                (InputKind::Mask, &b"mask 0"[..], first),
                (InputKind::Reading, &b"reading"[..], second),
                (InputKind::Mask, &b"mask 1"[..], third)
            ]
        );
        assert_eq!(replay(dir.path(), first, 2).unwrap().len(), 2);
        assert_eq!(replay(dir.path(), first, 1).unwrap().len(), 1, "the writer's segment is not replayed");
        release_before(dir.path(), third).unwrap();
        assert_eq!(segments(dir.path()).unwrap(), [1]);
    }
}
