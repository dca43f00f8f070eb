//! Mode-n unfolding (matricization) and folding.

use faer::Mat;

use crate::{Element, Tensor};

impl<T: Element> Tensor<T> {
    /// The mode-`mode` unfolding: an `I_n x prod(I_m, m != n)` matrix whose
    /// columns are the mode-n fibres.
    ///
    /// The columns are ordered as TensorLy orders them (`moveaxis(X, n, 0)`
    /// reshaped row-major): the remaining indices in their original order, the
    /// last varying fastest. Kolda and Bader's column-major convention orders the
    /// columns differently; the column space, and so every Tucker factor, is the
    /// same.
    ///
    /// # Panics
    /// If `mode >= self.order()`.
    #[track_caller]
    pub fn unfold(&self, mode: usize) -> Mat<T> {
        let (before, size, after) = self.split_at_mode(mode);
        let data = self.data();
        Mat::from_fn(size, before * after, |i, k| {
            let (b, a) = (k / after, k % after);
            data[(b * size + i) * after + a]
        })
    }

    /// The inverse of [`Tensor::unfold`]: folds an `I_n x prod(I_m, m != n)`
    /// matrix back into a tensor of `shape`.
    ///
    /// # Panics
    /// If `mode >= shape.len()` or the matrix does not have the unfolded size.
    #[track_caller]
    pub fn fold(matrix: faer::MatRef<'_, T>, mode: usize, shape: &[usize]) -> Self {
        assert!(mode < shape.len(), "mode {mode} out of range for shape {shape:?}");
        let size = shape[mode];
        let before: usize = shape[..mode].iter().product();
        let after: usize = shape[mode + 1..].iter().product();
        assert_eq!(
            (matrix.nrows(), matrix.ncols()),
            (size, before * after),
            "a mode-{mode} unfolding of shape {shape:?} must be {size} x {}",
            before * after
        );
        let mut data = Vec::with_capacity(size * before * after);
        for b in 0..before {
            for i in 0..size {
                for a in 0..after {
                    data.push(matrix[(i, b * after + a)]);
                }
            }
        }
        Self::new(shape, data).expect("the length is the product of the shape")
    }
}
