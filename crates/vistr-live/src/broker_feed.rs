//! A cell's feed from a broker: the messages its journal holds after its checkpoint
//! replayed first, then those the link receives, each through the cell's [`Arrivals`].
//!
//! The link ([`crate::mqtt`]) journals each message before acknowledging it and hands it
//! over on a channel; this side never touches the network. [`BrokerFeed::position`] is
//! what the cell's checkpoint saves; it is only taken between messages whose frames were all
//! handed out ([`BrokerFeed::settled`]), so a checkpoint never skips a frame.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::arrivals::{Arrivals, Outcome, ReadyFrame};
use crate::journal::{self, JournalPos};
use crate::protocol::{InputKind, Refusal};

/// A message the link received for a cell, journaled.
#[derive(Debug)]
pub struct Inbound {
    /// Mask or reading.
    pub kind: InputKind,
    /// The payload, as published.
    pub payload: Vec<u8>,
    /// The journal's place just after it.
    pub pos: JournalPos,
    /// When the link received it.
    pub received: Instant,
}

/// What a cell gets from the link to its broker.
#[derive(Debug)]
pub struct BrokerLink {
    /// Its messages, journaled.
    pub inbound: Receiver<Inbound>,
    /// The segment its journal's writer opened: what lies before it is replayed.
    pub live_segment: u64,
    /// Messages handed over and not yet taken (the feed takes them off).
    pub queued: Arc<AtomicU64>,
}

/// Where a broker feed is: what a checkpoint saves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrokerPosition {
    /// The journal's place after the last message taken in.
    pub journal: JournalPos,
    /// The arrivals' state then.
    pub arrivals: Arrivals,
}

/// What the feed gives the cell.
#[derive(Debug)]
pub enum BrokerEvent {
    /// A frame decided, and when its deciding message was received.
    Frame(ReadyFrame, Instant),
    /// A message refused.
    Refused {
        /// Mask or reading.
        kind: InputKind,
        /// Why.
        refusal: Refusal,
    },
    /// A message ignored as a duplicate.
    Duplicate,
}

/// A cell's feed from a broker; see the [module docs](self).
#[derive(Debug)]
pub struct BrokerFeed {
    journal_dir: PathBuf,
    arrivals: Arrivals,
    consumed: JournalPos,
    replay: VecDeque<(InputKind, Vec<u8>, JournalPos)>,
    inbound: Receiver<Inbound>,
    queued: Arc<AtomicU64>,
    out: VecDeque<BrokerEvent>,
    last_message: Option<Instant>,
    /// Whether the link is gone (the channel closed).
    closed: bool,
}

impl BrokerFeed {
    /// A feed resuming at `position`, replaying the journal in `journal_dir` up to the
    /// segment the link writes, then taking the link's messages.
    ///
    /// # Errors
    /// The journal not being readable.
    pub fn new(journal_dir: &Path, position: BrokerPosition, link: BrokerLink) -> std::io::Result<Self> {
        let BrokerLink { inbound, live_segment, queued } = link;
        let replay = journal::replay(journal_dir, position.journal, live_segment)?.into();
        Ok(Self {
            journal_dir: journal_dir.to_path_buf(),
            arrivals: position.arrivals,
            consumed: position.journal,
            replay,
            inbound,
            queued,
            out: VecDeque::new(),
            last_message: None,
            closed: false,
        })
    }

    /// The next event, waiting up to `wait` for a message; `None` when none came.
    pub fn next_event(&mut self, wait: Duration) -> Option<BrokerEvent> {
        if let Some(event) = self.out.pop_front() {
            return Some(event);
        }
        let replayed = !self.replay.is_empty();
        let message = if let Some((kind, payload, pos)) = self.replay.pop_front() {
            Inbound { kind, payload, pos, received: Instant::now() }
        } else if self.closed {
            std::thread::sleep(wait);
            return None;
        } else {
            match self.inbound.recv_timeout(wait) {
                Ok(message) => message,
                Err(RecvTimeoutError::Timeout) => return None,
                Err(RecvTimeoutError::Disconnected) => {
                    self.closed = true;
                    return None;
                }
            }
        };
        self.take(message, !replayed);
        self.out.pop_front()
    }

    /// A frame or notice already decided, without taking a new message.
    pub fn decided(&mut self) -> Option<BrokerEvent> {
        self.out.pop_front()
    }

    /// Takes in every message received so far (a graceful stop), then decides every frame
    /// received with what has arrived; their events follow ([`BrokerFeed::decided`]).
    pub fn flush(&mut self) {
        while let Some((kind, payload, pos)) = self.replay.pop_front() {
            self.take(Inbound { kind, payload, pos, received: Instant::now() }, false);
        }
        while let Ok(message) = self.inbound.try_recv() {
            self.take(message, true);
        }
        let now = Instant::now();
        for frame in self.arrivals.flush() {
            self.out.push_back(BrokerEvent::Frame(frame, now));
        }
    }

    /// Takes one message in; `from_link` when it came on the channel (not from the journal).
    fn take(&mut self, message: Inbound, from_link: bool) {
        let Inbound { kind, payload, pos, received } = message;
        if from_link {
            self.queued.fetch_sub(1, Ordering::Relaxed);
        }
        self.last_message = Some(received);
        let outcome = match kind {
            InputKind::Mask => self.arrivals.push_mask(payload),
            InputKind::Reading => self.arrivals.push_reading(&payload),
        };
        self.consumed = pos;
        self.queue(kind, outcome, received);
    }

    fn queue(&mut self, kind: InputKind, outcome: Outcome, received: Instant) {
        if let Some(refusal) = outcome.refused {
            self.out.push_back(BrokerEvent::Refused { kind, refusal });
        }
        if outcome.duplicate {
            self.out.push_back(BrokerEvent::Duplicate);
        }
        self.out.extend(outcome.frames.into_iter().map(|f| BrokerEvent::Frame(f, received)));
    }

    /// Whether every frame decided so far was handed out: a checkpoint may be taken.
    #[must_use]
    pub fn settled(&self) -> bool {
        self.out.is_empty()
    }

    /// Where the feed is (take it when [`BrokerFeed::settled`]).
    #[must_use]
    pub fn position(&self) -> BrokerPosition {
        BrokerPosition { journal: self.consumed, arrivals: self.arrivals.clone() }
    }

    /// Deletes the journal's segments before the position last checkpointed.
    ///
    /// # Errors
    /// A segment not being deleted.
    pub fn release(&self, checkpointed: JournalPos) -> std::io::Result<()> {
        journal::release_before(&self.journal_dir, checkpointed)
    }

    /// Messages waiting: the journal's left to replay and the link's queued.
    #[must_use]
    pub fn backlog(&self) -> u64 {
        self.replay.len() as u64 + self.queued.load(Ordering::Relaxed)
    }

    /// When the last message was received.
    #[must_use]
    pub fn last_message(&self) -> Option<Instant> {
        self.last_message
    }
}
