//! Live detection beside running robot cells.
//!
//! | concept | module |
//! | --- | --- |
#![forbid(unsafe_code)]
