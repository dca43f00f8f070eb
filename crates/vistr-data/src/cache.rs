//! The packed mask cache: one file per run holding its masks bit-packed, so a
//! second read skips PNG decoding.
//!
//! A cache file records each source PNG's size and modification time; it is
//! used only while all of them match, and every frame carries a CRC-32, so a
//! stale or damaged cache is never trusted (the reader falls back to the PNGs).
//! It is written to a temporary file and renamed, so a crash leaves either the
//! old cache or none, never a partial one.
//!
//! The object ids the masks were decoded with are part of the header too: a cache written
//! under other ids (or none) holds other masks and is stale.
//!
//! Layout (little-endian): `VSTRMASK`, version `u32` (2), height `u32`, width `u32`,
//! the number of object ids `u32` (0: none, the non-zero rule) and each id `u16`,
//! frames `u64`, then per frame its source's size `u64` and mtime `i64` (ns),
//! then a CRC-32 of all of the above; then per frame `height * words_per_row`
//! words `u64` followed by their CRC-32.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::layout::MaskFile;
use crate::mask::Mask;
use crate::object_ids::ObjectIds;

const MAGIC: &[u8; 8] = b"VSTRMASK";
/// 2: the header records the object ids.
const VERSION: u32 = 2;

/// What a run's cache must have been written from: the source files, the mask size and the
/// object ids they were decoded with.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CacheKey<'a> {
    pub files: &'a [MaskFile],
    pub height: usize,
    pub width: usize,
    pub ids: Option<&'a ObjectIds>,
}

/// Where a dataset's mask caches are kept.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum CacheLocation {
    /// `<dataset>/.vistr-cache/` (the default).
    #[default]
    BesideDataset,
    /// A folder of your choosing (for read-only datasets); one subfolder per dataset is not made,
    /// so give each dataset its own folder.
    Folder(PathBuf),
    /// No cache: always decode the PNGs.
    Off,
}

/// The state of one run's cache, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheState {
    /// Present and matching every source file.
    Fresh,
    /// Present but written from other files (or damaged): it will be rebuilt.
    Stale,
    /// Not written yet.
    Missing,
    /// Caching is off.
    Off,
}

/// The cache file of a run.
pub(crate) fn cache_path(folder: &Path, run_id: &str) -> PathBuf {
    folder.join(format!("{run_id}.vmask"))
}

fn header_bytes(key: CacheKey<'_>) -> Vec<u8> {
    let CacheKey { files, height, width, ids } = key;
    let ids = ids.map_or(&[][..], ObjectIds::as_slice);
    let mut header = Vec::with_capacity(32 + ids.len() * 2 + files.len() * 16);
    header.extend_from_slice(MAGIC);
    header.extend_from_slice(&VERSION.to_le_bytes());
    header.extend_from_slice(&(height as u32).to_le_bytes());
    header.extend_from_slice(&(width as u32).to_le_bytes());
    header.extend_from_slice(&(ids.len() as u32).to_le_bytes());
    for id in ids {
        header.extend_from_slice(&id.to_le_bytes());
    }
    header.extend_from_slice(&(files.len() as u64).to_le_bytes());
    for file in files {
        header.extend_from_slice(&file.len.to_le_bytes());
        header.extend_from_slice(&file.modified_ns.to_le_bytes());
    }
    let crc = crc32fast::hash(&header);
    header.extend_from_slice(&crc.to_le_bytes());
    header
}

/// Reads a fresh cache frame by frame.
pub(crate) struct CacheReader {
    input: BufReader<File>,
    height: usize,
    width: usize,
    buffer: Vec<u8>,
}

impl CacheReader {
    /// Opens the cache if it exists and was written from `key`; `None` otherwise.
    pub(crate) fn open(path: &Path, key: CacheKey<'_>) -> Option<Self> {
        let expected = header_bytes(key);
        let mut input = BufReader::with_capacity(1 << 20, File::open(path).ok()?);
        let mut found = vec![0; expected.len()];
        input.read_exact(&mut found).ok()?;
        (found == expected).then(|| Self { input, height: key.height, width: key.width, buffer: Vec::new() })
    }

    /// The state of the cache at `path` for these sources.
    pub(crate) fn state(path: &Path, key: CacheKey<'_>) -> CacheState {
        if !path.exists() {
            CacheState::Missing
        } else if Self::open(path, key).is_some() {
            CacheState::Fresh
        } else {
            CacheState::Stale
        }
    }

    /// The next frame's mask, or an error if the file is short or damaged.
    pub(crate) fn next_mask(&mut self) -> io::Result<Mask> {
        let words = self.height * self.width.div_ceil(64);
        self.buffer.resize(words * 8 + 4, 0);
        self.input.read_exact(&mut self.buffer)?;
        let (payload, crc) = self.buffer.split_at(words * 8);
        if crc32fast::hash(payload).to_le_bytes() != crc {
            return Err(io::Error::new(io::ErrorKind::InvalidData, "cache frame checksum mismatch"));
        }
        let data = payload.chunks_exact(8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes"))).collect();
        // A frame whose checksum matches was written from a valid mask.
        Ok(Mask::from_words(self.height, self.width, data))
    }
}

/// Writes a cache as masks stream past; only `finish` makes it visible.
pub(crate) struct CacheWriter {
    output: BufWriter<tempfile::NamedTempFile>,
    target: PathBuf,
    buffer: Vec<u8>,
}

impl CacheWriter {
    /// Starts a cache for these sources; `None` if the folder is not writable.
    pub(crate) fn create(path: &Path, key: CacheKey<'_>) -> Option<Self> {
        let folder = path.parent()?;
        std::fs::create_dir_all(folder).ok()?;
        let temp = tempfile::Builder::new().prefix(".vmask-").suffix(".tmp").tempfile_in(folder).ok()?;
        let mut output = BufWriter::with_capacity(1 << 20, temp);
        output.write_all(&header_bytes(key)).ok()?;
        Some(Self { output, target: path.to_path_buf(), buffer: Vec::new() })
    }

    /// Appends the next frame.
    pub(crate) fn push(&mut self, mask: &Mask) -> io::Result<()> {
        self.buffer.clear();
        for word in mask.words() {
            self.buffer.extend_from_slice(&word.to_le_bytes());
        }
        let crc = crc32fast::hash(&self.buffer);
        self.output.write_all(&self.buffer)?;
        self.output.write_all(&crc.to_le_bytes())
    }

    /// Flushes and renames the cache into place.
    pub(crate) fn finish(self) -> io::Result<()> {
        let temp = self.output.into_inner().map_err(|e| e.into_error())?;
        temp.as_file().sync_data()?;
        temp.persist(&self.target).map_err(|e| e.error)?;
        Ok(())
    }
}
