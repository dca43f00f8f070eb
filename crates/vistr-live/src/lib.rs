//! Live detection beside running robot cells.
//!
//! | concept | module |
//! | --- | --- |
//! | pairing each mask with the reported angles at its capture time | [`pairing`] |
#![forbid(unsafe_code)]

pub mod pairing;

pub use pairing::{Paired, Pairer, PairingError, PairingSettings, ReadingOutcome, ReadingRefusal};
