//! What identifies a fitted model's content, to bind state computed with it (a stream's
//! checkpoint) to it.

use std::fmt;

use serde::{Deserialize, Serialize};

/// What identifies a model's content: the CRC-32 and length of its encoded parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelFingerprint {
    /// CRC-32 of the encoded parts.
    pub crc32: u32,
    /// Their length in bytes.
    pub bytes: u64,
}

impl fmt::Display for ModelFingerprint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "model {:08x}, {} bytes", self.crc32, self.bytes)
    }
}
