#![doc = include_str!("../README.md")]
//!
//! # Modules
//! - [`Tensor`]: the dense tensor, its unfoldings, mode-n products and norms.
//! - [`Tucker`]: HOSVD ([`Tucker::hosvd`]) and HOOI ([`Tucker::hooi`]).
//! - [`ModeRank`], [`energy_rank`]: rank rules.
//! - [`principal_angles`], [`left_singular`], [`symmetric_eigen_descending`]:
//!   subspace helpers on faer matrices.
#![warn(missing_docs)]

mod element;
mod error;
mod norm;
mod product;
mod rank;
mod subspace;
mod tensor;
mod tucker;
mod unfold;

pub use element::Element;
pub use error::TensorError;
pub use rank::{ModeRank, energy_rank};
pub use subspace::{left_singular, principal_angles, symmetric_eigen_descending};
pub use tensor::Tensor;
pub use tucker::{HooiSettings, Tucker};

/// faer, re-exported so users name the same `Mat` type.
pub use faer;
