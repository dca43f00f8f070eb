//! `vistr.Dataset` and `vistr.Run`: a dataset in the interchange format, its runs as numpy
//! arrays (masks, reported and true angles in radians, timestamps).

use std::path::PathBuf;
use std::sync::Arc;

use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyIndexError, PyKeyError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vistr_data::{Angles, Dataset, Mask, Run, RunKind};

use crate::arrays;
use crate::detector::open_dataset;
use crate::errors::data_error;

/// A dataset folder (holding `dataset.json`), read and checked when opened.
#[pyclass(module = "vistr._vistr", name = "Dataset", frozen)]
pub struct PyDataset {
    inner: Arc<Dataset>,
}

/// One run of a dataset.
#[pyclass(module = "vistr._vistr", name = "Run", frozen)]
pub struct PyRun {
    dataset: Arc<Dataset>,
    index: usize,
}

fn angles_to_numpy<'py>(py: Python<'py>, angles: &Angles) -> Bound<'py, PyArray2<f64>> {
    arrays::rows_to_numpy(py, angles.frames(), angles.joints(), angles.as_slice().to_vec())
}

#[pymethods]
impl PyDataset {
    /// Opens the dataset at `path`; `cache=False` neither reads nor writes the packed mask cache.
    #[new]
    #[pyo3(signature = (path, *, cache = true))]
    fn new(py: Python<'_>, path: PathBuf, cache: bool) -> PyResult<Self> {
        let dataset = py.detach(|| open_dataset(&path, cache))?;
        Ok(Self { inner: Arc::new(dataset) })
    }

    /// The folder.
    #[getter]
    fn root(&self) -> PathBuf {
        self.inner.root().to_path_buf()
    }

    /// Robot model.
    #[getter]
    fn robot(&self) -> String {
        self.inner.info().robot.clone()
    }

    /// Joint names, in the column order of the angles.
    #[getter]
    fn joints(&self) -> Vec<String> {
        self.inner.info().joints.clone()
    }

    /// The unit of the angles on disk (`"deg"` or `"rad"`); in arrays they are radians.
    #[getter]
    fn angle_unit(&self) -> &'static str {
        self.inner.info().angle_unit.as_str()
    }

    /// Frames per second.
    #[getter]
    fn fps(&self) -> f64 {
        self.inner.info().fps
    }

    /// Mask height H.
    #[getter]
    fn height(&self) -> usize {
        self.inner.info().height
    }

    /// Mask width W.
    #[getter]
    fn width(&self) -> usize {
        self.inner.info().width
    }

    /// Nominal frames per cycle.
    #[getter]
    fn cycle_length(&self) -> usize {
        self.inner.info().cycle_length
    }

    /// Every run, in manifest order.
    #[getter]
    fn runs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, (0..self.inner.runs().len()).map(|index| self.run_at(index)))
    }

    /// The runs a fit uses: nominal, split "fit", without a camera fault.
    #[getter]
    fn fit_runs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let fit = (0..self.inner.runs().len()).filter(|&k| self.inner.runs()[k].info().is_fit());
        PyList::new(py, fit.map(|index| self.run_at(index)))
    }

    /// The run with this id.
    fn run(&self, id: &str) -> PyResult<PyRun> {
        self.inner
            .runs()
            .iter()
            .position(|r| r.id() == id)
            .map(|index| self.run_at(index))
            .ok_or_else(|| PyKeyError::new_err(format!("no run {id:?} in {}", self.inner.root().display())))
    }

    /// A run by id (`str`) or position (`int`).
    fn __getitem__(&self, key: &Bound<'_, PyAny>) -> PyResult<PyRun> {
        if let Ok(id) = key.extract::<String>() {
            return self.run(&id);
        }
        let Ok(k) = key.extract::<isize>() else {
            return Err(PyTypeError::new_err("a run is indexed by its id (str) or position (int)"));
        };
        let n = self.inner.runs().len() as isize;
        let index = if k < 0 { k + n } else { k };
        if !(0..n).contains(&index) {
            return Err(PyIndexError::new_err(format!("run {k} of {n}")));
        }
        Ok(self.run_at(index as usize))
    }

    fn __len__(&self) -> usize {
        self.inner.runs().len()
    }

    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(self.runs(py)?.as_any().try_iter()?.into_any())
    }

    fn __repr__(&self) -> String {
        let info = self.inner.info();
        format!(
            "Dataset({:?}, robot={:?}, joints={}, size=({}, {}), runs={})",
            self.inner.root().display().to_string(),
            info.robot,
            info.joints.len(),
            info.height,
            info.width,
            self.inner.runs().len()
        )
    }
}

impl PyDataset {
    fn run_at(&self, index: usize) -> PyRun {
        PyRun { dataset: Arc::clone(&self.inner), index }
    }
}

impl PyRun {
    fn run(&self) -> &Run {
        &self.dataset.runs()[self.index]
    }
}

#[pymethods]
impl PyRun {
    /// The run id.
    #[getter]
    fn id(&self) -> String {
        self.run().id().to_string()
    }

    /// `"nominal"` or `"attack"`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.run().info().kind {
            RunKind::Nominal { .. } => "nominal",
            RunKind::Attack(_) => "attack",
        }
    }

    /// A nominal run's split (`"fit"` or `"holdout"`); `None` for an attack run.
    #[getter]
    fn split(&self) -> Option<&'static str> {
        match self.run().info().kind {
            RunKind::Nominal { split } => Some(split.as_str()),
            RunKind::Attack(_) => None,
        }
    }

    /// Back-to-back cycles in the run.
    #[getter]
    fn cycles(&self) -> usize {
        self.run().info().cycles
    }

    /// An attack run's attack: `type`, `severity_cm`, `onset_frame`; `None` otherwise.
    #[getter]
    fn attack<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(a) = self.run().info().attack() else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("type", a.kind.as_str())?;
        d.set_item("severity_cm", a.severity_cm)?;
        d.set_item("onset_frame", a.onset_frame)?;
        Ok(Some(d))
    }

    /// The camera-side fault: `kind`, `onset_frame`, `end_frame`; `None` if there is none.
    #[getter]
    fn fault<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(f) = self.run().info().fault() else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("kind", f.kind.as_str())?;
        d.set_item("onset_frame", f.onset_frame)?;
        d.set_item("end_frame", f.end_frame)?;
        Ok(Some(d))
    }

    /// Timestamps (seconds), `(T,)`.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vec_to_numpy(py, self.run().times())
    }

    /// The controller's reported angles (radians), `(T, J)`.
    #[getter]
    fn reported<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        angles_to_numpy(py, self.run().reported())
    }

    /// The true angles (radians), `(T, J)`, when the dataset records them.
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        self.run().truth().map(|t| angles_to_numpy(py, t))
    }

    /// Every mask, `(T, H, W)` bool (decoded in parallel).
    fn masks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<bool>>> {
        let masks: Vec<Mask> = py.detach(|| self.run().load_masks()).map_err(data_error)?;
        let info = self.dataset.info();
        Ok(arrays::masks_to_numpy(py, &masks, info.height, info.width))
    }

    /// Mask `frame`, `(H, W)` bool.
    fn mask<'py>(&self, py: Python<'py>, frame: usize) -> PyResult<Bound<'py, PyArray2<bool>>> {
        if frame >= self.run().len() {
            return Err(PyIndexError::new_err(format!("frame {frame} of a run of {}", self.run().len())));
        }
        let mask = py.detach(|| self.run().mask(frame)).map_err(data_error)?;
        Ok(arrays::mask_to_numpy(py, &mask))
    }

    fn __len__(&self) -> usize {
        self.run().len()
    }

    fn __repr__(&self) -> String {
        format!("Run({:?}, kind={:?}, frames={})", self.run().id(), self.kind(), self.run().len())
    }
}
