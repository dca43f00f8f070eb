//! vistr from Python: the `vistr._vistr` extension module behind the `vistr` package.
//!
//! The Rust crates' names are kept: [`tr`] is `vistr_tr::TensorRegression`, [`gp`] the
//! matrix-variate GP of `vistr_gp`, [`gaussian`] its i.i.d. and phase-indexed models,
//! [`detector`] and [`stream`] `vistr_detect`'s detector and its stream, [`dataset`]
//! `vistr_data`'s reader. Numpy arrays come in through [`arrays`], which checks shapes,
//! dtypes and memory order in one place; errors go out through [`errors`]. Every fit and
//! every push runs with the GIL released. The Python-facing documentation is in the type
//! stubs (`python/vistr/_vistr.pyi`) and the crate's README.
//!
//! # Modules
//!
//! | concept | module |
//! | --- | --- |
//! | numpy arrays in and out: shapes, dtypes, memory order, mask bit-packing | [`arrays`] |
//! | Rust errors as Python exceptions | [`errors`] |
//! | the tensor regression | [`tr`] |
//! | the MVGP, the one-step predictor, metrics and the χ² threshold | [`gp`] |
//! | the i.i.d. and phase-indexed Gaussians | [`gaussian`] |
//! | the detector's settings from keywords | [`settings`] |
//! | the detector's Python handle (shared by the two below) | [`handle`] |
//! | the detector: fit, load, save, pickle | [`detector`] |
//! | the stream: push, checkpoints, pickle | [`stream`] |
//! | datasets and runs as arrays | [`dataset`] |

use pyo3::prelude::*;

pub mod arrays;
pub mod dataset;
pub mod detector;
pub mod errors;
pub mod gaussian;
pub mod gp;
pub mod handle;
pub mod settings;
pub mod stream;
pub mod tr;

/// The extension module.
#[pymodule]
fn _vistr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("VistrError", m.py().get_type::<errors::VistrError>())?;
    m.add_class::<tr::PyTensorRegression>()?;
    m.add_class::<gp::PyMvgp>()?;
    m.add_class::<gp::PyOneStepPredictor>()?;
    m.add_class::<gp::PyMetrics>()?;
    m.add_class::<gaussian::PyIidGaussian>()?;
    m.add_class::<gaussian::PyPhaseIndexed>()?;
    m.add_class::<handle::PyDetector>()?;
    m.add_class::<stream::PyStream>()?;
    m.add_class::<stream::PyFrameReport>()?;
    m.add_class::<dataset::PyDataset>()?;
    m.add_class::<dataset::PyRun>()?;
    m.add_function(wrap_pyfunction!(gp::profiled_log_likelihood, m)?)?;
    m.add_function(wrap_pyfunction!(gp::chi2_threshold, m)?)?;
    m.add_function(wrap_pyfunction!(detector::_detector_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(stream::_resume_stream, m)?)?;
    m.add_function(wrap_pyfunction!(arrays::_mask_roundtrip, m)?)?;
    m.add_function(wrap_pyfunction!(stream::_rust_push_seconds, m)?)?;
    Ok(())
}
