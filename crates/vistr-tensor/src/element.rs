//! The element types a [`Tensor`](crate::Tensor) can hold.

/// A real scalar a tensor can store: `f64` (the default) or `f32`.
///
/// `f32` halves the memory of large tensors and of mode products; reductions
/// ([`Tensor::inner`](crate::Tensor::inner), [`Tensor::frobenius_norm`](crate::Tensor::frobenius_norm))
/// always accumulate in `f64`. The Tucker decompositions work in `f64`; convert
/// with [`Tensor::to_f64`](crate::Tensor::to_f64).
pub trait Element: faer::traits::RealField + Copy + Send + Sync + 'static {
    /// Widens to `f64`.
    fn to_f64(self) -> f64;
    /// Narrows from `f64` (rounding for `f32`).
    fn from_f64(value: f64) -> Self;
}

impl Element for f64 {
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn from_f64(value: f64) -> Self {
        value
    }
}

impl Element for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline]
    #[allow(clippy::cast_possible_truncation)]
    fn from_f64(value: f64) -> Self {
        value as f32
    }
}
