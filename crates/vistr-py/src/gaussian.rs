//! `vistr.IidGaussian` and `vistr.PhaseIndexed`: the two residual models that are not
//! processes (`vistr_gp::gaussian`), behind the same one-step predictor as the MVGP.

use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vistr_gp::gaussian::{IidGaussian, IidSettings, PhaseIndexed, PhaseSettings};

use crate::arrays;
use crate::errors::vistr_error;
use crate::gp::{self, PyMetrics, PyOneStepPredictor};

/// One Gaussian `N(m̂_1, Σ̂_1)` for every frame: the paper's baseline.
#[pyclass(module = "vistr._vistr", name = "IidGaussian", frozen)]
pub struct PyIidGaussian {
    inner: IidGaussian,
}

#[pymethods]
impl PyIidGaussian {
    /// Fits to replications `(N, T, J)` or a list of `(T_i, J)` arrays (every frame one sample).
    #[staticmethod]
    fn fit(py: Python<'_>, residuals: &Bound<'_, PyAny>) -> PyResult<Self> {
        let settings = IidSettings::default().check().map_err(vistr_error)?;
        let reps = arrays::replications(residuals, "residuals")?;
        Ok(Self { inner: py.detach(|| settings.fit(&reps)).map_err(vistr_error)? })
    }

    /// `m̂_1`, `(J,)`.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        arrays::vec_to_numpy(py, self.inner.mean())
    }

    /// `Σ̂_1`, `(J, J)`.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::mat_to_numpy(py, self.inner.sigma().as_ref())
    }

    /// Frames fitted on (`N T`).
    #[getter]
    fn samples(&self) -> usize {
        self.inner.samples()
    }

    /// Joints J.
    #[getter]
    fn joints(&self) -> usize {
        vistr_gp::ResidualModel::joints(&self.inner)
    }

    /// A one-step predictor (the same distribution at every frame).
    fn one_step(&self) -> PyResult<PyOneStepPredictor> {
        gp::one_step(&self.inner, &gp::config(None, true, 0))
    }

    /// Each frame's `g_t`, `½ log|Σ̂_t|` and NLL term through `cycle` `(T, J)`.
    fn score_cycle<'py>(&self, py: Python<'py>, cycle: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        gp::score_cycle(py, &self.inner, &gp::config(None, true, 0), cycle)
    }

    /// The NLL and log-VOL over every frame of `cycles` (`(T, J)` or `(N, T, J)`).
    fn metrics(&self, py: Python<'_>, cycles: &Bound<'_, PyAny>) -> PyResult<PyMetrics> {
        gp::metrics(py, &self.inner, &gp::config(None, true, 0), cycles)
    }

    /// The mean per-frame negative log-likelihood of `cycles`.
    fn nll(&self, py: Python<'_>, cycles: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self.metrics(py, cycles)?.nll)
    }

    /// The mean per-frame `½ log|Σ̂_t|` (log-VOL) of `cycles`.
    fn log_vol(&self, py: Python<'_>, cycles: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self.metrics(py, cycles)?.log_vol)
    }

    fn __repr__(&self) -> String {
        format!("IidGaussian(joints={}, samples={})", self.joints(), self.inner.samples())
    }
}

/// A Gaussian per phase (frame) of the cycle, never conditioned on the cycle so far.
#[pyclass(module = "vistr._vistr", name = "PhaseIndexed", frozen)]
pub struct PyPhaseIndexed {
    inner: PhaseIndexed,
}

#[pymethods]
impl PyPhaseIndexed {
    /// Fits to replications `(N, T, J)` or a list of `(T_i, J)` arrays (phase p is row p).
    #[staticmethod]
    #[pyo3(signature = (residuals, *, smoothing = None, floor_fraction = None, phase_sd = None))]
    fn fit(
        py: Python<'_>,
        residuals: &Bound<'_, PyAny>,
        smoothing: Option<usize>,
        floor_fraction: Option<f64>,
        phase_sd: Option<f64>,
    ) -> PyResult<Self> {
        let d = PhaseSettings::default();
        let settings = PhaseSettings {
            smoothing: smoothing.unwrap_or(d.smoothing),
            floor_fraction: floor_fraction.unwrap_or(d.floor_fraction),
            phase_sd: phase_sd.unwrap_or(d.phase_sd),
        }
        .check()
        .map_err(vistr_error)?;
        let reps = arrays::replications(residuals, "residuals")?;
        Ok(Self { inner: py.detach(|| settings.fit(&reps)).map_err(vistr_error)? })
    }

    /// The number of phases P.
    #[getter]
    fn phases(&self) -> usize {
        self.inner.phases()
    }

    /// Joints J.
    #[getter]
    fn joints(&self) -> usize {
        vistr_gp::ResidualModel::joints(&self.inner)
    }

    /// The mean per phase, `(P, J)`.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_phase(py, |p| self.inner.mean(p))
    }

    /// The predictive sd per phase, `(P, J)`.
    #[getter]
    fn sd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.per_phase(py, |p| self.inner.sd(p))
    }

    /// The correlation of the standardized residuals, `(J, J)`.
    #[getter]
    fn correlation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::mat_to_numpy(py, self.inner.correlation().as_ref())
    }

    /// The sd floor applied.
    #[getter]
    fn floor(&self) -> f64 {
        self.inner.floor()
    }

    /// Replications per phase, `(P,)`.
    #[getter]
    fn count<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<usize>> {
        numpy::PyArray1::from_iter(py, (0..self.inner.phases()).map(|p| self.inner.count(p)))
    }

    /// Replications fitted on.
    #[getter]
    fn replications(&self) -> usize {
        self.inner.replications()
    }

    /// A one-step predictor, scoring up to `extra_frames` past the last phase.
    #[pyo3(signature = (*, extra_frames = 0))]
    fn one_step(&self, extra_frames: usize) -> PyResult<PyOneStepPredictor> {
        gp::one_step(&self.inner, &gp::config(None, true, extra_frames))
    }

    /// Each frame's `g_t`, `½ log|Σ̂_t|` and NLL term through `cycle` `(T, J)`.
    #[pyo3(signature = (cycle, *, extra_frames = 0))]
    fn score_cycle<'py>(
        &self,
        py: Python<'py>,
        cycle: &Bound<'py, PyAny>,
        extra_frames: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        gp::score_cycle(py, &self.inner, &gp::config(None, true, extra_frames), cycle)
    }

    /// The NLL and log-VOL over every frame of `cycles` (`(T, J)` or `(N, T, J)`).
    #[pyo3(signature = (cycles, *, extra_frames = 0))]
    fn metrics(&self, py: Python<'_>, cycles: &Bound<'_, PyAny>, extra_frames: usize) -> PyResult<PyMetrics> {
        gp::metrics(py, &self.inner, &gp::config(None, true, extra_frames), cycles)
    }

    /// The mean per-frame negative log-likelihood of `cycles`.
    #[pyo3(signature = (cycles, *, extra_frames = 0))]
    fn nll(&self, py: Python<'_>, cycles: &Bound<'_, PyAny>, extra_frames: usize) -> PyResult<f64> {
        Ok(self.metrics(py, cycles, extra_frames)?.nll)
    }

    /// The mean per-frame `½ log|Σ̂_t|` (log-VOL) of `cycles`.
    #[pyo3(signature = (cycles, *, extra_frames = 0))]
    fn log_vol(&self, py: Python<'_>, cycles: &Bound<'_, PyAny>, extra_frames: usize) -> PyResult<f64> {
        Ok(self.metrics(py, cycles, extra_frames)?.log_vol)
    }

    fn __repr__(&self) -> String {
        format!("PhaseIndexed(phases={}, joints={})", self.inner.phases(), self.joints())
    }
}

impl PyPhaseIndexed {
    /// A `(P, J)` array of one value per phase and joint.
    fn per_phase<'py, 'a>(&'a self, py: Python<'py>, row: impl Fn(usize) -> &'a [f64]) -> Bound<'py, PyArray2<f64>> {
        let (p, j) = (self.inner.phases(), self.joints());
        let data: Vec<f64> = (0..p).flat_map(|k| row(k).iter().copied()).collect();
        arrays::rows_to_numpy(py, p, j, data)
    }
}
