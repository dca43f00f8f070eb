//! The Python handle of a fitted detector: its type alone, so that the stream (which holds one)
//! and the detector's methods (one of which opens a stream) need not import each other.

use pyo3::prelude::*;
use vistr_detect::Detector;

/// A fitted detector: a state estimator, a residual model and a threshold.
#[pyclass(module = "vistr._vistr", name = "Detector", frozen)]
pub struct PyDetector {
    pub(crate) inner: Detector,
}
