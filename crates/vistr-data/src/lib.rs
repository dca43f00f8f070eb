//! placeholder lib: filled in below
mod mask;
pub use mask::Mask;
