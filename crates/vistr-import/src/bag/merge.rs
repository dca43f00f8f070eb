//! Log-time order across the storage files of one bag: a k-way merge of per-file streams that
//! are each in log-time order.
//!
//! Ties go to the file listed first, and within a file to the message stored first, so the order
//! is stable. A file is opened only once the merge reaches the starting time the metadata gives
//! for it (files without one are opened at once): a bag split into many per-file compressed
//! parts then has about one part decompressed at a time, not all of them.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::path::PathBuf;

use super::{BagError, RawMessage, Stream};

/// One storage file not opened yet.
pub(crate) struct Pending<'a> {
    /// The file, for errors.
    pub path: PathBuf,
    /// Its position in the bag's file list: the tie-breaker.
    pub order: usize,
    /// The log time of its first message, if the metadata says.
    pub start_ns: Option<u64>,
    /// Opens its stream.
    pub open: Box<dyn FnOnce() -> Result<Stream, BagError> + Send + 'a>,
}

/// An open file: its stream and the message at its head.
struct Open {
    path: PathBuf,
    stream: Stream,
    head: RawMessage,
}

/// A message from the merge, with the file it came from.
pub(crate) struct Merged {
    pub path: PathBuf,
    pub message: RawMessage,
}

pub(crate) struct Merge<'a> {
    pending: VecDeque<Pending<'a>>,
    open: Vec<Option<Open>>,
    heap: BinaryHeap<Reverse<(u64, usize)>>,
    last_ns: Option<u64>,
    failed: bool,
    deferred: Option<BagError>,
}

impl<'a> Merge<'a> {
    pub(crate) fn new(mut files: Vec<Pending<'a>>) -> Merge<'a> {
        // Files without a known start first, then by start; stable, so ties keep the list order.
        files.sort_by_key(|f| f.start_ns.map_or((0, 0), |s| (1, s)));
        let n = files.iter().map(|f| f.order + 1).max().unwrap_or(0);
        Merge {
            pending: files.into(),
            open: (0..n).map(|_| None).collect(),
            heap: BinaryHeap::new(),
            last_ns: None,
            failed: false,
            deferred: None,
        }
    }

    /// Opens every pending file that may hold a message before the current earliest head.
    fn open_due(&mut self) -> Result<(), BagError> {
        while let Some(next) = self.pending.front() {
            let due = match (next.start_ns, self.heap.peek()) {
                (Some(start), Some(Reverse((head, _)))) => start <= *head,
                _ => true,
            };
            if !due {
                break;
            }
            let file = self.pending.pop_front().expect("front exists");
            let mut stream = (file.open)()?;
            match stream.next() {
                None => {}
                Some(Err(e)) => return Err(e),
                Some(Ok(head)) => {
                    if let Some(last) = self.last_ns.filter(|&l| head.log_time_ns < l) {
                        return Err(BagError::OutOfOrder {
                            path: file.path,
                            detail: format!(
                                "its first message at {} ns precedes messages already read from \
                                 other files (up to {last} ns): the metadata's starting_time for it \
                                 ({} ns) is wrong",
                                head.log_time_ns,
                                file.start_ns.unwrap_or(0)
                            ),
                        });
                    }
                    self.heap.push(Reverse((head.log_time_ns, file.order)));
                    self.open[file.order] = Some(Open { path: file.path, stream, head });
                }
            }
        }
        Ok(())
    }

    fn step(&mut self) -> Result<Option<Merged>, BagError> {
        self.open_due()?;
        let Some(Reverse((time, slot))) = self.heap.pop() else {
            return Ok(None);
        };
        let Open { path, mut stream, head } = self.open[slot].take().expect("a heap entry has an open file");
        match stream.next() {
            None => {}
            Some(Err(e)) => self.deferred = Some(e),
            Some(Ok(next)) if next.log_time_ns < time => {
                self.deferred = Some(BagError::OutOfOrder {
                    path: path.clone(),
                    detail: format!("a message at {} ns follows one at {time} ns", next.log_time_ns),
                });
            }
            Some(Ok(next)) => {
                self.heap.push(Reverse((next.log_time_ns, slot)));
                self.open[slot] = Some(Open { path: path.clone(), stream, head: next });
            }
        }
        self.last_ns = Some(time);
        Ok(Some(Merged { path, message: head }))
    }
}

impl Iterator for Merge<'_> {
    type Item = Result<Merged, BagError>;

    /// After an error, the merge ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if let Some(e) = self.deferred.take() {
            self.failed = true;
            return Some(Err(e));
        }
        match self.step() {
            Ok(m) => m.map(Ok),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    fn message(t: u64, tag: &str) -> RawMessage {
        RawMessage { topic: Arc::from("/t"), log_time_ns: t, data: tag.as_bytes().to_vec() }
    }

    /// A file of messages (time, tag); `opened` records when it was opened.
    fn file<'a>(
        order: usize,
        start_ns: Option<u64>,
        messages: &[(u64, &str)],
        opened: &'a Mutex<Vec<usize>>,
    ) -> Pending<'a> {
        let messages: Vec<_> = messages.iter().map(|&(t, tag)| Ok(message(t, tag))).collect();
        Pending {
            path: PathBuf::from(format!("f{order}")),
            order,
            start_ns,
            open: Box::new(move || {
                opened.lock().unwrap().push(order);
                Ok(Box::new(messages.into_iter()) as Stream)
            }),
        }
    }

    fn tags(merge: Merge) -> Vec<String> {
        merge.map(|m| String::from_utf8(m.unwrap().message.data).unwrap()).collect()
    }

    #[test]
    fn merges_overlapping_files_stably() {
        let opened = Mutex::new(vec![]);
        let merge = Merge::new(vec![
            file(0, None, &[(1, "a1"), (5, "a5"), (5, "a5b"), (9, "a9")], &opened),
            file(1, None, &[(0, "b0"), (5, "b5"), (10, "b10")], &opened),
            file(2, None, &[], &opened),
        ]);
        assert_eq!(tags(merge), ["b0", "a1", "a5", "a5b", "b5", "a9", "b10"]);
    }

    #[test]
    fn opens_a_file_only_when_its_start_is_reached() {
        let opened = Mutex::new(vec![]);
        let mut merge = Merge::new(vec![
            file(0, Some(0), &[(0, "a0"), (4, "a4")], &opened),
            file(1, Some(5), &[(5, "b5"), (8, "b8")], &opened),
        ]);
        assert_eq!(merge.next().unwrap().unwrap().message.log_time_ns, 0);
        assert_eq!(*opened.lock().unwrap(), [0]);
        assert_eq!(merge.next().unwrap().unwrap().message.log_time_ns, 4);
        assert_eq!(merge.next().unwrap().unwrap().message.log_time_ns, 5);
        assert_eq!(*opened.lock().unwrap(), [0, 1]);
        assert_eq!(tags(merge), ["b8"]);
    }

    #[test]
    fn a_wrong_starting_time_is_an_error_not_a_misorder() {
        let opened = Mutex::new(vec![]);
        let merge = Merge::new(vec![
            file(0, Some(0), &[(0, "a0"), (3, "a3"), (6, "a6")], &opened),
            file(1, Some(5), &[(2, "b2")], &opened),
        ]);
        let results: Vec<_> = merge.collect();
        let err = results.last().unwrap().as_ref().err().unwrap().to_string();
        assert!(err.starts_with("f1: messages out of log-time order"), "{err}");
    }

    #[test]
    fn a_file_out_of_order_is_an_error_after_its_good_messages() {
        let opened = Mutex::new(vec![]);
        let merge = Merge::new(vec![file(0, None, &[(3, "a3"), (1, "a1")], &opened)]);
        let results: Vec<_> = merge.collect();
        assert_eq!(results.len(), 2);
        assert!(results[0].is_ok());
        let err = results[1].as_ref().err().unwrap().to_string();
        assert!(err.contains("a message at 1 ns follows one at 3 ns"), "{err}");
    }
}
