//! Mode-n products with a matrix and with a vector.

use faer::{Accum, MatMut, MatRef, Par};

use crate::{Element, Tensor};

impl<T: Element> Tensor<T> {
    /// The mode-n product `X x_n U` with `U` of shape `J x I_n`: every mode-n
    /// fibre is multiplied by `U`, so mode `mode` becomes of size `J`.
    ///
    /// # Panics
    /// If `mode >= self.order()` or `u.ncols() != I_n`.
    #[track_caller]
    pub fn mode_product(&self, mode: usize, u: MatRef<'_, T>) -> Self {
        let (before, size, after) = self.split_at_mode(mode);
        assert_eq!(u.ncols(), size, "mode-{mode} product needs a matrix with {size} columns, got {}", u.ncols());
        let rows = u.nrows();
        let mut shape = self.shape().to_vec();
        shape[mode] = rows;
        let mut out = Self::zeros(&shape);
        if out.is_empty() || size == 0 {
            return out;
        }
        let src = self.data();
        let dst = out.data_mut();
        for b in 0..before {
            // Each slice of the row-major tensor is a `size x after` row-major matrix.
            let block = MatRef::from_row_major_slice(&src[b * size * after..(b + 1) * size * after], size, after);
            let target =
                MatMut::from_row_major_slice_mut(&mut dst[b * rows * after..(b + 1) * rows * after], rows, after);
            faer::linalg::matmul::matmul(target, Accum::Replace, u, block, T::one(), Par::Seq);
        }
        out
    }

    /// The product `X x_n U^T`, with `U` of shape `I_n x R` (a factor matrix):
    /// the projection of mode `mode` onto the columns of `U`.
    ///
    /// # Panics
    /// If `mode >= self.order()` or `u.nrows() != I_n`.
    #[track_caller]
    pub fn mode_product_transposed(&self, mode: usize, u: MatRef<'_, T>) -> Self {
        self.mode_product(mode, u.transpose())
    }

    /// Mode-n products with several matrices, `X x_{m_1} U_1 x_{m_2} U_2 ...`,
    /// skipping the mode `skip` if given. `matrices[m]` multiplies mode `m`;
    /// with `transpose`, the transposes are used (`U_m` is then `I_m x R_m`).
    ///
    /// # Panics
    /// If there is not one matrix per mode or a size does not match.
    #[track_caller]
    pub fn multi_mode_product(&self, matrices: &[MatRef<'_, T>], skip: Option<usize>, transpose: bool) -> Self {
        assert_eq!(matrices.len(), self.order(), "one matrix per mode is needed");
        let mut out = self.clone();
        for (mode, u) in matrices.iter().enumerate() {
            if Some(mode) == skip {
                continue;
            }
            out = if transpose { out.mode_product_transposed(mode, *u) } else { out.mode_product(mode, *u) };
        }
        out
    }

    /// The mode-n product with a vector, `X x̄_n v`: contracts mode `mode`
    /// with `v`, so the result has one mode fewer.
    ///
    /// # Panics
    /// If `mode >= self.order()` or `v.len() != I_n`.
    #[track_caller]
    pub fn mode_vector_product(&self, mode: usize, v: &[T]) -> Self {
        let (before, size, after) = self.split_at_mode(mode);
        assert_eq!(v.len(), size, "mode-{mode} vector product needs a vector of length {size}, got {}", v.len());
        let mut shape = self.shape().to_vec();
        shape.remove(mode);
        let mut out = Self::zeros(&shape);
        let src = self.data();
        let dst = out.data_mut();
        for b in 0..before {
            let target = &mut dst[b * after..(b + 1) * after];
            for (i, &weight) in v.iter().enumerate() {
                let fibre = &src[(b * size + i) * after..(b * size + i + 1) * after];
                for (t, &x) in target.iter_mut().zip(fibre) {
                    *t += weight * x;
                }
            }
        }
        out
    }
}
