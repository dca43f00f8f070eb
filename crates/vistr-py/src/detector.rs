//! `vistr.Detector`: fitted from a dataset folder or from arrays, loaded and saved as a
//! model file, pickled through its bytes.

use std::path::PathBuf;

use numpy::PyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use vistr_data::{Angles, CacheLocation, Dataset, OpenOptions, model_file};
use vistr_detect::{Accumulation, Detector, DetectorParts, MODEL_KIND, MODEL_VERSION, ModelInfo, TrainingRun};

use crate::arrays::{self, Axis};
use crate::errors::{data_error, dataset_errors, detect_error, vistr_error};
use crate::handle::PyDetector;
use crate::settings::fit_request;
use crate::stream::PyStream;

/// Opens a dataset, every problem the reader found in one error.
pub fn open_dataset(path: &std::path::Path, cache: bool) -> PyResult<Dataset> {
    let cache = if cache { CacheLocation::BesideDataset } else { CacheLocation::Off };
    Dataset::load(path, &OpenOptions { cache }).map_err(|errors| dataset_errors(path, errors))
}

/// A detector from the bytes of its model file.
#[pyfunction]
pub fn _detector_from_bytes(data: &[u8]) -> PyResult<PyDetector> {
    let parts: DetectorParts =
        model_file::from_bytes("<detector bytes>", data, MODEL_KIND, MODEL_VERSION).map_err(data_error)?;
    Ok(PyDetector { inner: Detector::from_parts(parts).map_err(detect_error)? })
}

#[pymethods]
impl PyDetector {
    /// Loads a model file written by `vistr fit` or `Detector.save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: Detector::load(&path).map_err(detect_error)? })
    }

    /// Saves the detector to a model file (written atomically).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.inner.save(path).map_err(detect_error)
    }

    /// Fits on a dataset folder's nominal fit runs, as `vistr fit --data DIR` does.
    #[staticmethod]
    #[pyo3(signature = (dataset, *, cache = true, **settings))]
    fn fit(py: Python<'_>, dataset: PathBuf, cache: bool, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let request = fit_request(py, settings)?;
        // Bad settings are refused before the dataset is read.
        request.checked(0)?;
        let data = open_dataset(&dataset, cache)?;
        let info = data.info();
        let checked = request.checked(info.width)?;
        let fit_runs: Vec<&vistr_data::Run> = data.fit_runs().collect();
        if fit_runs.is_empty() {
            return Err(vistr_error(format!(
                "{}: no nominal run has split \"fit\"",
                dataset.join("dataset.json").display()
            )));
        }
        let model_info = ModelInfo::of_dataset(info);
        let detector = py.detach(|| {
            let runs = fit_runs
                .iter()
                .map(|run| TrainingRun::from_run(run, || {}))
                .collect::<Result<Vec<_>, _>>()
                .map_err(data_error)?;
            checked.fit(model_info, &runs, &|_, _, _| {}).map_err(detect_error)
        })?;
        Ok(Self { inner: detector })
    }

    /// Fits on runs given as arrays: masks `(T_i, H, W)` and reported angles `(T_i, J)`
    /// (radians) per run.
    #[staticmethod]
    #[pyo3(signature = (masks_per_run, angles_per_run, *, joints = None, fps = 30.0, robot = "unknown",
        run_ids = None, **settings))]
    #[allow(clippy::too_many_arguments)]
    fn fit_arrays(
        py: Python<'_>,
        masks_per_run: &Bound<'_, PyAny>,
        angles_per_run: &Bound<'_, PyAny>,
        joints: Option<Vec<String>>,
        fps: f64,
        robot: &str,
        run_ids: Option<Vec<String>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let request = fit_request(py, settings)?;
        request.checked(0)?;
        let masks = arrays::items(masks_per_run, "masks_per_run")?;
        let angles = arrays::items(angles_per_run, "angles_per_run")?;
        if masks.len() != angles.len() {
            return Err(PyValueError::new_err(format!(
                "masks_per_run has {} runs, angles_per_run {}",
                masks.len(),
                angles.len()
            )));
        }
        if let Some(ids) = &run_ids
            && ids.len() != masks.len()
        {
            return Err(PyValueError::new_err(format!("run_ids has {} ids for {} runs", ids.len(), masks.len())));
        }
        let mut size: Option<(usize, usize)> = None;
        let mut j = joints.as_ref().map(Vec::len);
        let mut runs = Vec::with_capacity(masks.len());
        for (k, (m, a)) in masks.iter().zip(&angles).enumerate() {
            let axes = match size {
                Some((h, w)) => [Axis::any("T"), Axis::of("H", h), Axis::of("W", w)],
                None => [Axis::any("T"), Axis::any("H"), Axis::any("W")],
            };
            let array = arrays::masks(m, &format!("masks_per_run[{k}]"), &axes)?;
            let (h, w) = array.size();
            size = Some((h, w));
            let frames = array.frames();
            let joints_axis = j.map_or(Axis::any("J"), |j| Axis::of("J", j));
            let (_, jj, values) = arrays::rows(a, &format!("angles_per_run[{k}]"), Axis::of("T", frames), joints_axis)?;
            j = Some(jj);
            let pixels = array.slice()?;
            let masks = py.detach(|| pixels.all_masks(frames, h, w));
            let id = run_ids.as_ref().map_or_else(|| format!("run-{k}"), |ids| ids[k].clone());
            runs.push(TrainingRun { id, masks, reported: Angles::from_rows(jj, values) });
        }
        let (Some((height, width)), Some(j)) = (size, j) else {
            return Err(PyValueError::new_err("masks_per_run: no run given"));
        };
        let info = ModelInfo {
            robot: robot.to_string(),
            joints: joints.unwrap_or_else(|| (0..j).map(|k| format!("j{k}")).collect()),
            fps,
            height,
            width,
            // Masks given as arrays are already the robot's (no label image to decode).
            object_ids: None,
        };
        let checked = request.checked(width)?;
        let detector = py.detach(|| checked.fit(info, &runs, &|_, _, _| {})).map_err(detect_error)?;
        Ok(Self { inner: detector })
    }

    /// The detector as the bytes of its model file (what `save` writes).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = model_file::to_bytes(MODEL_KIND, MODEL_VERSION, self.inner.parts()).map_err(data_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// A detector from `to_bytes`'s bytes.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        _detector_from_bytes(data)
    }

    /// Pickled through its model-file bytes.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let rebuild = py.import("vistr._vistr")?.getattr("_detector_from_bytes")?;
        PyTuple::new(py, [rebuild, PyTuple::new(py, [self.to_bytes(py)?])?.into_any()])
    }

    /// A new stream, at the first frame of a cycle.
    fn stream(&self) -> PyStream {
        PyStream::new(self.inner.stream())
    }

    /// Joint names, in the order of the reported angles.
    #[getter]
    fn joints(&self) -> Vec<String> {
        self.inner.info().joints.clone()
    }

    /// The robot, as the dataset names it.
    #[getter]
    fn robot(&self) -> String {
        self.inner.info().robot.clone()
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

    /// The threshold in force: an alarm when the statistic exceeds it.
    #[getter]
    fn threshold(&self) -> f64 {
        self.inner.threshold().value
    }

    /// The rule that chose the threshold: `"bootstrap"`, `"calibrated"` or `"chi2"`.
    #[getter]
    fn threshold_rule(&self) -> &'static str {
        self.inner.threshold().rule.name()
    }

    /// The target false-alarm rate per frame.
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.threshold().alpha
    }

    /// The state estimator: `"tr"` or `"cnn"`.
    #[getter]
    fn estimator(&self) -> &'static str {
        self.inner.parts().estimator.name()
    }

    /// The residual model: `"mvgp"`, `"iid"` or `"phase"`.
    #[getter]
    fn residuals(&self) -> &'static str {
        self.inner.parts().residuals.name()
    }

    /// The tested statistic: `"per_frame"`, `"cusum"`, `"mewma"` or `"glr"`.
    #[getter]
    fn accumulation(&self) -> &'static str {
        match self.inner.parts().accumulation {
            Accumulation::PerFrame => "per_frame",
            Accumulation::Cusum { .. } => "cusum",
            Accumulation::Mewma { .. } => "mewma",
            Accumulation::Glr { .. } => "glr",
        }
    }

    /// The residual covariance Σ (radians²), `(J, J)`.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::mat_to_numpy(py, self.inner.sigma().as_ref())
    }

    /// The ids of the runs it was fitted on.
    #[getter]
    fn fit_runs(&self) -> Vec<String> {
        self.inner.parts().summary.fit_runs.clone()
    }

    /// What identifies the model's content (checkpoints are bound to it).
    #[getter]
    fn fingerprint(&self) -> PyResult<String> {
        Ok(self.inner.fingerprint().map_err(detect_error)?.to_string())
    }

    fn __repr__(&self) -> String {
        let info = self.inner.info();
        format!(
            "Detector(estimator={:?}, residuals={:?}, accumulation={:?}, threshold={}, joints={:?}, size=({}, {}))",
            self.estimator(),
            self.residuals(),
            self.accumulation(),
            self.inner.threshold().value,
            info.joints,
            info.height,
            info.width
        )
    }
}
