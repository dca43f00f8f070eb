//! A serde-friendly dense matrix for model files (faer's `Mat` has no serde).

use serde::{Deserialize, Serialize};

/// A dense `rows` x `cols` matrix stored row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl StoredMatrix {
    /// A matrix from row-major data.
    ///
    /// # Panics
    /// If `data.len() != rows * cols`.
    #[track_caller]
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Self {
        assert_eq!(data.len(), rows * cols, "{} values for a {rows} x {cols} matrix", data.len());
        Self { rows, cols, data }
    }

    /// A matrix whose entry `(i, j)` is `entry(i, j)`.
    pub fn from_fn(rows: usize, cols: usize, mut entry: impl FnMut(usize, usize) -> f64) -> Self {
        let data = (0..rows * cols).map(|k| entry(k / cols.max(1), k % cols.max(1))).collect();
        Self { rows, cols, data }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Entry `(i, j)`.
    ///
    /// # Panics
    /// If out of range.
    #[track_caller]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        assert!(i < self.rows && j < self.cols, "entry ({i}, {j}) of a {} x {} matrix", self.rows, self.cols);
        self.data[i * self.cols + j]
    }

    /// The row-major data.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// Whether any entry is NaN or infinite (a loaded model must not be).
    pub fn has_non_finite(&self) -> bool {
        self.data.iter().any(|x| !x.is_finite())
    }
}
