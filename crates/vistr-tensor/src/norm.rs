//! Inner product and Frobenius norm.

use crate::{Element, Tensor};

impl<T: Element> Tensor<T> {
    /// The inner product `<X, Y> = sum X(i) Y(i)`, accumulated in `f64`.
    ///
    /// # Panics
    /// If the shapes differ.
    #[track_caller]
    pub fn inner(&self, other: &Self) -> f64 {
        assert_eq!(self.shape(), other.shape(), "inner product of tensors of different shapes");
        self.data().iter().zip(other.data()).map(|(a, b)| a.to_f64() * b.to_f64()).sum()
    }

    /// The Frobenius norm `sqrt(<X, X>)`, accumulated in `f64`.
    pub fn frobenius_norm(&self) -> f64 {
        self.data().iter().map(|a| a.to_f64() * a.to_f64()).sum::<f64>().sqrt()
    }

    /// The Frobenius norm of `self - other`, accumulated in `f64`.
    ///
    /// # Panics
    /// If the shapes differ.
    #[track_caller]
    pub fn distance(&self, other: &Self) -> f64 {
        assert_eq!(self.shape(), other.shape(), "distance between tensors of different shapes");
        self.data().iter().zip(other.data()).map(|(a, b)| (a.to_f64() - b.to_f64()).powi(2)).sum::<f64>().sqrt()
    }
}
