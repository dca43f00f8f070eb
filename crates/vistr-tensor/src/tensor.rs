//! The dense N-way tensor type.

use crate::{Element, TensorError};

/// A dense N-way tensor stored row-major (the last index varies fastest), as
/// numpy and TensorLy store theirs.
///
/// Order 0 (a scalar, shape `[]`, one element) is allowed: it is what a mode-n
/// product with a vector leaves of a vector.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor<T: Element = f64> {
    shape: Vec<usize>,
    data: Vec<T>,
}

impl<T: Element> Tensor<T> {
    /// Wraps row-major `data` of the given `shape`.
    ///
    /// # Errors
    /// [`TensorError::DataLength`] if `data.len()` is not the product of `shape`.
    pub fn new(shape: &[usize], data: Vec<T>) -> Result<Self, TensorError> {
        let expected = shape.iter().product::<usize>();
        if data.len() != expected {
            return Err(TensorError::DataLength { shape: shape.to_vec(), expected, got: data.len() });
        }
        Ok(Self { shape: shape.to_vec(), data })
    }

    /// A tensor of zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Self { shape: shape.to_vec(), data: vec![T::zero(); shape.iter().product()] }
    }

    /// Builds a tensor from a function of the multi-index.
    pub fn from_fn(shape: &[usize], mut f: impl FnMut(&[usize]) -> T) -> Self {
        let len = shape.iter().product::<usize>();
        let mut index = vec![0; shape.len()];
        let mut data = Vec::with_capacity(len);
        for _ in 0..len {
            data.push(f(&index));
            // Advance the row-major multi-index.
            for axis in (0..shape.len()).rev() {
                index[axis] += 1;
                if index[axis] < shape[axis] {
                    break;
                }
                index[axis] = 0;
            }
        }
        Self { shape: shape.to_vec(), data }
    }

    /// The size of each mode.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The number of modes.
    pub fn order(&self) -> usize {
        self.shape.len()
    }

    /// The number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the tensor has no elements (some mode has size 0).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The row-major data.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The row-major data, mutably.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Gives up the tensor and returns its row-major data.
    pub fn into_data(self) -> Vec<T> {
        self.data
    }

    /// The flat row-major offset of a multi-index.
    ///
    /// # Panics
    /// If `index` has the wrong length or an entry is out of range.
    #[track_caller]
    pub fn offset(&self, index: &[usize]) -> usize {
        assert_eq!(index.len(), self.order(), "index {index:?} for a tensor of shape {:?}", self.shape);
        let mut offset = 0;
        for (axis, (&i, &n)) in index.iter().zip(&self.shape).enumerate() {
            assert!(i < n, "index {i} out of range for mode {axis} of size {n}");
            offset = offset * n + i;
        }
        offset
    }

    /// The element at a multi-index.
    ///
    /// # Panics
    /// If `index` has the wrong length or an entry is out of range.
    #[track_caller]
    pub fn get(&self, index: &[usize]) -> T {
        self.data[self.offset(index)]
    }

    /// The index of the first non-finite element, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.data.iter().position(|x| !x.to_f64().is_finite())
    }

    /// Checks that every element is finite.
    ///
    /// # Errors
    /// [`TensorError::NonFinite`] naming the first offending flat index.
    pub fn check_finite(&self) -> Result<(), TensorError> {
        match self.first_non_finite() {
            Some(index) => Err(TensorError::NonFinite { index }),
            None => Ok(()),
        }
    }

    /// Converts to `f64`.
    pub fn to_f64(&self) -> Tensor<f64> {
        Tensor { shape: self.shape.clone(), data: self.data.iter().map(|x| x.to_f64()).collect() }
    }

    /// Converts to `f32` (rounding).
    pub fn to_f32(&self) -> Tensor<f32> {
        Tensor { shape: self.shape.clone(), data: self.data.iter().map(|x| f32::from_f64(x.to_f64())).collect() }
    }

    /// Splits the shape around `mode`: (product of the sizes before, size of
    /// `mode`, product of the sizes after). A row-major tensor is then a stack of
    /// `before` row-major matrices of `size x after`.
    ///
    /// # Panics
    /// If `mode >= self.order()`.
    #[track_caller]
    pub(crate) fn split_at_mode(&self, mode: usize) -> (usize, usize, usize) {
        assert!(mode < self.order(), "mode {mode} out of range for a tensor of order {}", self.order());
        let before = self.shape[..mode].iter().product();
        let after = self.shape[mode + 1..].iter().product();
        (before, self.shape[mode], after)
    }
}
