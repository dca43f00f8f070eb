//! Streaming a run's masks: from the cache when it is fresh, otherwise by
//! decoding PNGs in parallel chunks (and writing the cache on the way).

use std::collections::VecDeque;
use std::path::PathBuf;

use rayon::prelude::*;

use crate::cache::{CacheKey, CacheReader, CacheWriter};
use crate::error::Result;
use crate::layout::MaskFile;
use crate::mask::Mask;
use crate::object_ids::ObjectIds;
use crate::png_io::read_mask_png_labels;

/// Frames decoded per parallel chunk: enough to keep every thread busy, few
/// enough that memory stays bounded (about 5 MB at 480 x 640).
const CHUNK: usize = 128;

/// An iterator over a run's masks in frame order; see [`crate::Run::masks`].
///
/// Holds at most one chunk of decoded frames, whatever the run's length.
pub struct MaskStream<'a> {
    files: &'a [MaskFile],
    height: usize,
    width: usize,
    ids: Option<&'a ObjectIds>,
    next: usize,
    cache_path: Option<PathBuf>,
    reader: Option<CacheReader>,
    writer: Option<CacheWriter>,
    decoded: VecDeque<Result<Mask>>,
}

impl<'a> MaskStream<'a> {
    pub(crate) fn new(key: CacheKey<'a>, cache_path: Option<PathBuf>) -> Self {
        let reader = cache_path.as_deref().and_then(|p| CacheReader::open(p, key));
        let writer = match (&reader, &cache_path) {
            (None, Some(path)) => CacheWriter::create(path, key),
            _ => None,
        };
        let CacheKey { files, height, width, ids } = key;
        Self { files, height, width, ids, next: 0, cache_path, reader, writer, decoded: VecDeque::new() }
    }

    /// Whether the masks are being read from a fresh cache.
    pub fn from_cache(&self) -> bool {
        self.reader.is_some()
    }

    fn decode_chunk(&mut self) {
        let end = (self.next + self.decoded.len() + CHUNK).min(self.files.len());
        let start = self.next + self.decoded.len();
        let (height, width, ids) = (self.height, self.width, self.ids);
        let chunk: Vec<Result<Mask>> = self.files[start..end]
            .par_iter()
            .map(|file| read_mask_png_labels(&file.path, height, width, ids))
            .collect();
        self.decoded.extend(chunk);
    }

    fn next_from_png(&mut self) -> Result<Mask> {
        if self.decoded.is_empty() {
            self.decode_chunk();
        }
        let result = self.decoded.pop_front().expect("a chunk holds the next frame");
        match &result {
            Ok(mask) => {
                if let Some(writer) = &mut self.writer
                    && writer.push(mask).is_err()
                {
                    self.writer = None;
                }
            }
            // A run with a bad frame is not cached.
            Err(_) => self.writer = None,
        }
        result
    }
}

impl Iterator for MaskStream<'_> {
    type Item = Result<Mask>;

    fn next(&mut self) -> Option<Result<Mask>> {
        if self.next == self.files.len() {
            if let Some(writer) = self.writer.take() {
                // The cache only saves time: failing to write it is not an error.
                let _ = writer.finish();
            }
            return None;
        }
        let item = match self.reader.as_mut().map(CacheReader::next_mask) {
            Some(Ok(mask)) => Ok(mask),
            Some(Err(_)) => {
                // A damaged cache: drop it and decode from this frame on.
                self.reader = None;
                if let Some(path) = &self.cache_path {
                    let _ = std::fs::remove_file(path);
                }
                self.next_from_png()
            }
            None => self.next_from_png(),
        };
        self.next += 1;
        Some(item)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.files.len() - self.next;
        (left, Some(left))
    }
}

impl ExactSizeIterator for MaskStream<'_> {}
