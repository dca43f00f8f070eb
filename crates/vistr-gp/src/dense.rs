//! Matrices as plain row-major values, and back.
//!
//! The fits take faer `Mat<f64>`s (one frame a row, one joint a column);
//! [`mat_from_row_major`] builds one from a plain row-major slice, checking
//! its length. faer's `Mat` has no serde support, so fitted models store
//! their matrices as [`RowMajor`] and hand out `Mat`s.

use faer::{Mat, MatRef};

use crate::error::{GpError, Result};

/// A `rows × cols` matrix from `data`, row after row: entry `(i, j)` is
/// `data[i · cols + j]`. For a cycle of residuals that is `T` frames of `J`
/// joints, frame after frame.
///
/// ```
/// let m = vistr_gp::mat_from_row_major(2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])?;
/// assert_eq!((m.nrows(), m.ncols(), m[(1, 0)]), (2, 3, 4.0));
/// let short = vistr_gp::mat_from_row_major(2, 3, &[1.0; 5]).unwrap_err();
/// assert_eq!(short, vistr_gp::GpError::RowMajorLength { rows: 2, cols: 3, got: 5 });
/// assert_eq!(short.to_string(), "5 row-major values given for a 2x3 matrix, which needs 6");
/// # Ok::<(), vistr_gp::GpError>(())
/// ```
///
/// # Errors
/// [`GpError::RowMajorLength`] if `data.len() != rows · cols` (values are not
/// checked here; the fits refuse non-finite ones, naming frame and joint).
pub fn mat_from_row_major(rows: usize, cols: usize, data: &[f64]) -> Result<Mat<f64>> {
    if rows.checked_mul(cols) != Some(data.len()) {
        return Err(GpError::RowMajorLength { rows, cols, got: data.len() });
    }
    Ok(Mat::from_fn(rows, cols, |i, j| data[i * cols + j]))
}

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
