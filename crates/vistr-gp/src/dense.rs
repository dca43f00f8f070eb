//! Matrices in a serialisable form: rows, columns and row-major values.
//!
//! faer's `Mat` has no serde support, so fitted models store their matrices
//! as [`RowMajor`] and hand out `Mat`s.

use faer::{Mat, MatRef};

/// A dense matrix as `rows`, `cols` and a flat row-major `data` vector.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RowMajor {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// `rows · cols` values, row after row.
    pub data: Vec<f64>,
}

impl RowMajor {
    /// Copies a faer matrix.
    pub fn from_mat(m: MatRef<'_, f64>) -> Self {
        let mut data = Vec::with_capacity(m.nrows() * m.ncols());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                data.push(m[(i, j)]);
            }
        }
        Self { rows: m.nrows(), cols: m.ncols(), data }
    }

    /// A faer copy.
    ///
    /// # Panics
    /// If `data.len() != rows · cols` (a corrupted value).
    #[track_caller]
    pub fn to_mat(&self) -> Mat<f64> {
        assert!(
            self.data.len() == self.rows * self.cols,
            "row-major data has {} values for a {}x{} matrix",
            self.data.len(),
            self.rows,
            self.cols
        );
        Mat::from_fn(self.rows, self.cols, |i, j| self.data[i * self.cols + j])
    }

    /// Row `i` as a slice.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }
}
