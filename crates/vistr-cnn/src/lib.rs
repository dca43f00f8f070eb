#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod error;
mod input;
mod model;
mod network;
mod train;

pub use error::{CnnError, Result, StoredModelError};
pub use input::{downsample, input_size};
pub use model::{CnnModel, EpochReport, MODEL_KIND, MODEL_VERSION};
pub use train::{CheckedCnnSettings, CnnSettings};
