//! `vistr.TensorRegression`: the bilinear tensor regression from masks to joint angles
//! (`vistr_tr`).

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyInt, PyString};
use vistr_data::Angles;
use vistr_tr::{AlsSettings, Intercept, ModeRank, TensorRegression, TrError, TrSettings};

use crate::arrays::{self, Axis};
use crate::errors::{data_error, vistr_error};

/// A Rust `TrError` as a Python exception.
pub fn tr_error(error: TrError) -> PyErr {
    match error {
        TrError::Data(data) => data_error(data),
        other => vistr_error(other),
    }
}

/// A rank rule: a float in (0, 1] (the energy share to keep), an int (that many
/// components) or `"full"`.
fn mode_rank(name: &str, value: &Bound<'_, PyAny>) -> PyResult<ModeRank> {
    if value.is_instance_of::<PyString>() && value.extract::<String>()? == "full" {
        return Ok(ModeRank::Full);
    }
    if value.is_instance_of::<PyInt>() {
        return Ok(ModeRank::Fixed(value.extract()?));
    }
    match value.extract::<f64>() {
        Ok(share) => Ok(ModeRank::Energy(share)),
        Err(_) => Err(PyValueError::new_err(format!(
            "{name}: expected an energy share in (0, 1], a number of components or \"full\", got {value}"
        ))),
    }
}

/// The fitted tensor regression `â = Σ_r B_h^r X B_w^r + b`.
#[pyclass(module = "vistr._vistr", name = "TensorRegression", frozen)]
pub struct PyTensorRegression {
    pub(crate) inner: TensorRegression,
}

#[pymethods]
impl PyTensorRegression {
    /// Fits on masks `(T, H, W)` (bool or uint8) and their angles `(T, J)`.
    #[staticmethod]
    #[pyo3(signature = (masks, angles, *, terms = 1, rank_h = None, rank_w = None, intercept = true,
        ridge = 0.0, coefficient_ridge = 0.0, tol = 1e-6, max_iter = 10_000))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        masks: &Bound<'_, PyAny>,
        angles: &Bound<'_, PyAny>,
        terms: usize,
        rank_h: Option<&Bound<'_, PyAny>>,
        rank_w: Option<&Bound<'_, PyAny>>,
        intercept: bool,
        ridge: f64,
        coefficient_ridge: f64,
        tol: f64,
        max_iter: usize,
    ) -> PyResult<Self> {
        let defaults = TrSettings::default();
        let settings = TrSettings {
            rank_h: rank_h.map(|r| mode_rank("rank_h", r)).transpose()?.unwrap_or(defaults.rank_h),
            rank_w: rank_w.map(|r| mode_rank("rank_w", r)).transpose()?.unwrap_or(defaults.rank_w),
            als: AlsSettings { tol, max_iter, ridge, coefficient_ridge, ..AlsSettings::default() },
            intercept: if intercept { Intercept::Fitted } else { Intercept::None },
            terms,
        };
        let checked = settings.check().map_err(tr_error)?;
        let masks = arrays::masks(masks, "masks", &[Axis::any("T"), Axis::any("H"), Axis::any("W")])?;
        let frames = masks.frames();
        let (rows, joints, values) = arrays::rows(angles, "angles", Axis::of("T", frames), Axis::any("J"))?;
        debug_assert_eq!(rows, frames);
        let (h, w) = masks.size();
        let pixels = masks.slice()?;
        let model = py
            .detach(|| {
                let masks = pixels.all_masks(frames, h, w);
                checked.fit(&masks, &Angles::from_rows(joints, values))
            })
            .map_err(tr_error)?;
        Ok(Self { inner: model })
    }

    /// The estimated angles: `(J,)` for one mask `(H, W)`, `(T, J)` for masks `(T, H, W)`.
    fn predict<'py>(&self, py: Python<'py>, masks: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = (self.inner.height(), self.inner.width());
        let one = masks.cast::<numpy::PyUntypedArray>().is_ok_and(|a| numpy::PyUntypedArrayMethods::ndim(a) == 2);
        if one {
            let array = arrays::masks(masks, "masks", &[Axis::of("H", h), Axis::of("W", w)])?;
            let pixels = array.slice()?;
            let estimate = py.detach(|| self.inner.predict(&pixels.mask(0, h, w))).map_err(tr_error)?;
            return Ok(PyArray1::from_vec(py, estimate).into_any());
        }
        let array = arrays::masks(masks, "masks", &[Axis::any("T"), Axis::of("H", h), Axis::of("W", w)])?;
        let frames = array.frames();
        let pixels = array.slice()?;
        let estimates = py.detach(|| self.inner.predict_batch(&pixels.all_masks(frames, h, w))).map_err(tr_error)?;
        let joints = self.inner.joints();
        Ok(arrays::rows_to_numpy(py, frames, joints, estimates.into_vec()).into_any())
    }

    /// Saves the model (a model file of `vistr_tr`).
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        self.inner.save(path).map_err(tr_error)
    }

    /// Loads a model saved by `save`.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self { inner: TensorRegression::load(path).map_err(tr_error)? })
    }

    /// Mask height H.
    #[getter]
    fn height(&self) -> usize {
        self.inner.height()
    }

    /// Mask width W.
    #[getter]
    fn width(&self) -> usize {
        self.inner.width()
    }

    /// Number of joints J.
    #[getter]
    fn joints(&self) -> usize {
        self.inner.joints()
    }

    /// Number of bilinear terms R.
    #[getter]
    fn terms(&self) -> usize {
        self.inner.terms()
    }

    /// The constant term b, `(J,)`.
    #[getter]
    fn intercept<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vec_to_numpy(py, self.inner.intercept())
    }

    /// Term r's `B_h^r`, `(J, H)`.
    #[pyo3(signature = (r = 0))]
    fn b_h<'py>(&self, py: Python<'py>, r: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.term(r)?;
        Ok(arrays::mat_to_numpy(py, self.inner.b_h_term(r).as_ref()))
    }

    /// Term r's `B_w^r`, `(W,)`, of unit norm.
    #[pyo3(signature = (r = 0))]
    fn b_w<'py>(&self, py: Python<'py>, r: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.term(r)?;
        Ok(arrays::vec_to_numpy(py, self.inner.b_w_term(r)))
    }

    /// How the fit went.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.report();
        let d = PyDict::new(py);
        d.set_item("frames", r.frames)?;
        d.set_item("rank_h", r.rank_h)?;
        d.set_item("rank_w", r.rank_w)?;
        d.set_item("terms", r.terms)?;
        d.set_item("kept_share_h", r.kept_share_h)?;
        d.set_item("kept_share_w", r.kept_share_w)?;
        d.set_item("iterations", r.iterations)?;
        d.set_item("converged", r.converged)?;
        d.set_item("objective", arrays::vec_to_numpy(py, &r.objective))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let r = self.inner.report();
        format!(
            "TensorRegression(height={}, width={}, joints={}, terms={}, rank_h={}, rank_w={})",
            self.inner.height(),
            self.inner.width(),
            self.inner.joints(),
            self.inner.terms(),
            r.rank_h,
            r.rank_w
        )
    }
}

impl PyTensorRegression {
    /// Refuses a term index past R.
    fn term(&self, r: usize) -> PyResult<()> {
        if r < self.inner.terms() {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!("r = {r}: the model has {} term(s)", self.inner.terms())))
        }
    }
}
