//! `vistr.Mvgp`, the one-step predictor every residual model hands out, the profiled
//! likelihood, the metrics (NLL, log-VOL) and the χ² threshold (`vistr_gp`).

use std::sync::Mutex;

use faer::Mat;
use numpy::{PyArray3, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use vistr_gp::{
    Centered, FrameScore, Hyperparameters, JitterPolicy, KernelFamily, LikelihoodMethod, MeanUncertainty, Metrics,
    Mvgp, MvgpParameters, MvgpSettings, OneStepConfig, OneStepPredictor, ResidualModel, SigmaEstimate, Window,
};

use crate::arrays::{self, Axis};
use crate::errors::vistr_error;

/// A kernel family by its short name: `"se"`, `"m32"` or `"m52"`.
pub fn family(name: &str) -> PyResult<KernelFamily> {
    match name {
        "se" | "squared_exponential" => Ok(KernelFamily::SquaredExponential),
        "m32" | "matern32" => Ok(KernelFamily::Matern32),
        "m52" | "matern52" => Ok(KernelFamily::Matern52),
        other => Err(PyValueError::new_err(format!(
            "family = {other:?}: expected \"se\" (squared exponential), \"m32\" or \"m52\" (Matérn 3/2, 5/2)"
        ))),
    }
}

/// The short name of a kernel family.
pub fn family_name(family: KernelFamily) -> &'static str {
    match family {
        KernelFamily::SquaredExponential => "se",
        KernelFamily::Matern32 => "m32",
        KernelFamily::Matern52 => "m52",
    }
}

fn method(name: &str) -> PyResult<LikelihoodMethod> {
    match name {
        "auto" => Ok(LikelihoodMethod::Auto),
        "dense" => Ok(LikelihoodMethod::Dense),
        "levinson" => Ok(LikelihoodMethod::Levinson),
        other => {
            Err(PyValueError::new_err(format!("method = {other:?}: expected \"auto\", \"dense\" or \"levinson\"")))
        }
    }
}

fn method_name(method: LikelihoodMethod) -> &'static str {
    match method {
        LikelihoodMethod::Auto => "auto",
        LikelihoodMethod::Dense => "dense",
        LikelihoodMethod::Levinson => "levinson",
    }
}

/// The one-step configuration from `window` (`None`: every earlier frame of the cycle),
/// `mean_uncertainty` and `extra_frames`.
pub fn config(window: Option<usize>, mean_uncertainty: bool, extra_frames: usize) -> OneStepConfig {
    OneStepConfig {
        window: window.map_or(Window::All, Window::Last),
        mean_uncertainty: if mean_uncertainty { MeanUncertainty::Include } else { MeanUncertainty::Ignore },
        extra_frames,
    }
}

/// Cycles to score: one `(T, J)` array, or `(N, T, J)` / a list of `(T, J)` arrays.
pub fn cycles(obj: &Bound<'_, PyAny>, joints: usize) -> PyResult<Vec<Mat<f64>>> {
    let one = obj.cast::<PyUntypedArray>().is_ok_and(|a| a.ndim() == 2);
    if one {
        return Ok(vec![arrays::matrix(obj, "cycles", Axis::any("T"), Axis::of("J", joints))?]);
    }
    let cycles = arrays::replications(obj, "cycles")?;
    if let Some(c) = cycles.iter().find(|c| c.ncols() != joints) {
        return Err(PyValueError::new_err(format!(
            "cycles: expected (T, J) arrays with J = {joints}, got {} columns",
            c.ncols()
        )));
    }
    Ok(cycles)
}

/// Every frame of every cycle scored by a fresh predictor of `model` (reset per cycle).
fn score_all(
    py: Python<'_>,
    model: &(dyn ResidualModel + Sync),
    config: &OneStepConfig,
    cycles: &[Mat<f64>],
) -> PyResult<Vec<FrameScore>> {
    py.detach(|| {
        let mut predictor = model.predictor(config)?;
        let mut scores = Vec::new();
        for cycle in cycles {
            scores.extend(vistr_gp::score_cycle(predictor.as_mut(), cycle.as_ref())?);
        }
        Ok(scores)
    })
    .map_err(|e: vistr_gp::GpError| vistr_error(e))
}

/// `score_cycle`: each frame's `g_t`, `½ log|Σ̂_t|` and NLL term, as arrays.
pub fn score_cycle<'py>(
    py: Python<'py>,
    model: &(dyn ResidualModel + Sync),
    config: &OneStepConfig,
    cycle: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let cycle = arrays::matrix(cycle, "cycle", Axis::any("T"), Axis::of("J", model.joints()))?;
    let scores = score_all(py, model, config, std::slice::from_ref(&cycle))?;
    scores_dict(py, &scores)
}

/// Frame scores as a dict of arrays.
fn scores_dict<'py>(py: Python<'py>, scores: &[FrameScore]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let column = |f: fn(&FrameScore) -> f64| arrays::vec_to_numpy(py, &scores.iter().map(f).collect::<Vec<_>>());
    d.set_item("mahalanobis", column(|s| s.mahalanobis))?;
    d.set_item("half_log_det", column(|s| s.half_log_det))?;
    d.set_item("nll", column(|s| s.nll))?;
    Ok(d)
}

/// `metrics`: the NLL and log-VOL over every frame of `cycles`.
pub fn metrics(
    py: Python<'_>,
    model: &(dyn ResidualModel + Sync),
    config: &OneStepConfig,
    cycles_obj: &Bound<'_, PyAny>,
) -> PyResult<PyMetrics> {
    let cycles = cycles(cycles_obj, model.joints())?;
    let scores = score_all(py, model, config, &cycles)?;
    Metrics::from_scores(&scores)
        .map(|inner| PyMetrics { nll: inner.nll, log_vol: inner.log_vol, frames: inner.frames })
        .ok_or_else(|| PyValueError::new_err("cycles: no frame to score"))
}

/// A predictor of `model` as a Python object.
pub fn one_step(model: &dyn ResidualModel, config: &OneStepConfig) -> PyResult<PyOneStepPredictor> {
    let inner = model.predictor(config).map_err(vistr_error)?;
    Ok(PyOneStepPredictor { inner: Mutex::new(inner) })
}

/// The NLL and log-VOL of scored frames (the paper's Section 6 metrics).
#[pyclass(module = "vistr._vistr", name = "Metrics", frozen, get_all)]
pub struct PyMetrics {
    /// Mean per-frame negative log-likelihood.
    pub(crate) nll: f64,
    /// Mean per-frame `½ log|Σ̂_t|`.
    pub(crate) log_vol: f64,
    /// Frames averaged.
    pub(crate) frames: usize,
}

#[pymethods]
impl PyMetrics {
    fn __repr__(&self) -> String {
        format!("Metrics(nll={}, log_vol={}, frames={})", self.nll, self.log_vol, self.frames)
    }
}

/// A stateful one-step-ahead predictor through one cycle at a time.
#[pyclass(module = "vistr._vistr", name = "OneStepPredictor", frozen)]
pub struct PyOneStepPredictor {
    inner: Mutex<Box<dyn OneStepPredictor>>,
}

impl PyOneStepPredictor {
    fn with<T>(&self, f: impl FnOnce(&mut dyn OneStepPredictor) -> vistr_gp::Result<T>) -> PyResult<T> {
        let mut guard = self.inner.lock().map_err(|_| PyRuntimeError::new_err("the predictor's lock is poisoned"))?;
        f(guard.as_mut()).map_err(vistr_error)
    }
}

#[pymethods]
impl PyOneStepPredictor {
    /// Number of joints J.
    #[getter]
    fn joints(&self) -> PyResult<usize> {
        self.with(|p| Ok(p.joints()))
    }

    /// The frame the next `step` scores.
    #[getter]
    fn next_frame(&self) -> PyResult<usize> {
        self.with(|p| Ok(p.next_frame()))
    }

    /// Forgets the current cycle.
    fn reset(&self) -> PyResult<()> {
        self.with(|p| {
            p.reset();
            Ok(())
        })
    }

    /// The predictive distribution of the next frame: `N(mean, omega * sigma)`.
    fn predict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.with(|p| p.predict())?;
        let d = PyDict::new(py);
        d.set_item("frame", p.frame)?;
        d.set_item("mean", arrays::vec_to_numpy(py, &p.mean))?;
        d.set_item("omega", p.omega)?;
        d.set_item("sigma", arrays::mat_to_numpy(py, p.sigma.as_ref()))?;
        Ok(d)
    }

    /// Scores `residual` `(J,)` as the next frame, then appends it to the history.
    fn step<'py>(&self, py: Python<'py>, residual: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let joints = self.joints()?;
        let r = arrays::vector(residual, "residual", Axis::of("J", joints))?;
        let s = self.with(|p| p.step(&r))?;
        let d = PyDict::new(py);
        d.set_item("frame", s.frame)?;
        d.set_item("mahalanobis", s.mahalanobis)?;
        d.set_item("half_log_det", s.half_log_det)?;
        d.set_item("nll", s.nll)?;
        Ok(d)
    }

    /// Advances one frame without an observation.
    fn skip(&self) -> PyResult<()> {
        self.with(|p| p.skip())
    }
}

/// The matrix-variate GP `R ~ MN(M, K', Σ)` on a time grid.
#[pyclass(module = "vistr._vistr", name = "Mvgp", frozen)]
pub struct PyMvgp {
    inner: Mvgp,
}

#[pymethods]
impl PyMvgp {
    /// An MVGP with known parameters: mean `(T, J)`, Σ `(J, J)`, `ℓ`, `σ²`.
    #[new]
    #[pyo3(signature = (mean, sigma, length_scale, noise_variance, *, family = "se", step = 1.0))]
    fn new(
        mean: &Bound<'_, PyAny>,
        sigma: &Bound<'_, PyAny>,
        length_scale: f64,
        noise_variance: f64,
        family: &str,
        step: f64,
    ) -> PyResult<Self> {
        let mean = arrays::matrix(mean, "mean", Axis::any("T"), Axis::any("J"))?;
        let j = mean.ncols();
        let sigma = arrays::matrix(sigma, "sigma", Axis::of("J", j), Axis::of("J", j))?;
        let inner = Mvgp::new(MvgpParameters {
            family: self::family(family)?,
            hyperparameters: Hyperparameters { length_scale, noise_variance },
            step,
            mean,
            sigma,
        })
        .map_err(vistr_error)?;
        Ok(Self { inner })
    }

    /// Fits by maximum likelihood to replications `(N, T, J)`.
    #[staticmethod]
    #[pyo3(signature = (residuals, *, family = "se", step = 1.0, sigma_estimate = "ml", initial = None,
        max_iters = 100, method = "auto"))]
    // Python keywords, one per setting.
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        residuals: &Bound<'_, PyAny>,
        family: &str,
        step: f64,
        sigma_estimate: &str,
        initial: Option<(f64, f64)>,
        max_iters: u64,
        method: &str,
    ) -> PyResult<Self> {
        let sigma_estimate = match sigma_estimate {
            "ml" => SigmaEstimate::MaximumLikelihood,
            "unbiased" => SigmaEstimate::Unbiased,
            other => {
                return Err(PyValueError::new_err(format!(
                    "sigma_estimate = {other:?}: expected \"ml\" (S/(NT), the paper's) or \"unbiased\""
                )));
            }
        };
        let settings = MvgpSettings {
            family: self::family(family)?,
            step,
            sigma_estimate,
            initial: initial.map(|(length_scale, noise_variance)| Hyperparameters { length_scale, noise_variance }),
            max_iters,
            method: self::method(method)?,
            ..MvgpSettings::default()
        }
        .check()
        .map_err(vistr_error)?;
        let reps = arrays::replications(residuals, "residuals")?;
        let inner = py.detach(|| settings.fit(&reps)).map_err(vistr_error)?;
        Ok(Self { inner })
    }

    /// `(length_scale, noise_variance)` as a dict.
    #[getter]
    fn hyperparameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let h = self.inner.hyperparameters();
        let d = PyDict::new(py);
        d.set_item("length_scale", h.length_scale)?;
        d.set_item("noise_variance", h.noise_variance)?;
        Ok(d)
    }

    /// `ℓ`, in units of `step`.
    #[getter]
    fn length_scale(&self) -> f64 {
        self.inner.hyperparameters().length_scale
    }

    /// `σ²`, relative to the unit signal variance.
    #[getter]
    fn noise_variance(&self) -> f64 {
        self.inner.hyperparameters().noise_variance
    }

    /// The kernel family: `"se"`, `"m32"` or `"m52"`.
    #[getter]
    fn family(&self) -> &'static str {
        family_name(self.inner.family())
    }

    /// Frames T of the grid.
    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames()
    }

    /// Joints J.
    #[getter]
    fn joints(&self) -> usize {
        self.inner.joints()
    }

    /// N, the replications fitted on (0 for a model built with known parameters).
    #[getter]
    fn replications(&self) -> usize {
        self.inner.replications()
    }

    /// The prior mean M, `(T, J)`.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        arrays::mat_to_numpy(py, self.inner.mean().as_ref())
    }

    /// Σ, `(J, J)`.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        arrays::mat_to_numpy(py, self.inner.sigma().as_ref())
    }

    /// How the fit went (`None` for a model built with known parameters).
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = self.inner.report() else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("initial", (r.initial.length_scale, r.initial.noise_variance))?;
        d.set_item("iterations", r.iterations)?;
        d.set_item("evaluations", r.evaluations)?;
        d.set_item("termination", &r.termination)?;
        d.set_item("jitter", r.jitter)?;
        d.set_item("gradient", (r.gradient[0], r.gradient[1]))?;
        d.set_item("method", method_name(r.method))?;
        Ok(Some(d))
    }

    /// The maximised log-likelihood of the fit (`residuals=None`), or the log-density of
    /// replications `(N, T, J)` under this model, summed over them.
    #[pyo3(signature = (residuals = None))]
    fn log_likelihood(&self, py: Python<'_>, residuals: Option<&Bound<'_, PyAny>>) -> PyResult<Option<f64>> {
        let Some(residuals) = residuals else { return Ok(self.inner.log_likelihood()) };
        let reps = cycles(residuals, self.inner.joints())?;
        if let Some(r) = reps.iter().find(|r| r.nrows() != self.inner.frames()) {
            return Err(PyValueError::new_err(format!(
                "residuals: expected (T, J) replications with T = {}, got T = {}",
                self.inner.frames(),
                r.nrows()
            )));
        }
        let dist = self.inner.distribution().map_err(vistr_error)?;
        Ok(Some(py.detach(|| reps.iter().map(|r| dist.log_density(r.as_ref())).sum())))
    }

    /// `n` replications `(n, T, J)` drawn from the model with a ChaCha8 generator seeded
    /// with `seed` (the draws of `vistr-gp`'s own tests for the same seed).
    #[pyo3(signature = (n, seed = 0))]
    fn sample<'py>(&self, py: Python<'py>, n: usize, seed: u64) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let dist = self.inner.distribution().map_err(vistr_error)?;
        let (t, j) = (self.inner.frames(), self.inner.joints());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let draws: Vec<Mat<f64>> = py.detach(|| (0..n).map(|_| dist.sample(&mut rng)).collect());
        let values = numpy::ndarray::Array3::from_shape_fn((n, t, j), |(k, r, c)| draws[k][(r, c)]);
        Ok(numpy::IntoPyArray::into_pyarray(values, py))
    }

    /// A one-step predictor for a new cycle.
    #[pyo3(signature = (*, window = None, mean_uncertainty = true, extra_frames = 0))]
    fn one_step(
        &self,
        window: Option<usize>,
        mean_uncertainty: bool,
        extra_frames: usize,
    ) -> PyResult<PyOneStepPredictor> {
        one_step(&self.inner, &config(window, mean_uncertainty, extra_frames))
    }

    /// Each frame's `g_t`, `½ log|Σ̂_t|` and NLL term through `cycle` `(T, J)`.
    #[pyo3(signature = (cycle, *, window = None, mean_uncertainty = true, extra_frames = 0))]
    fn score_cycle<'py>(
        &self,
        py: Python<'py>,
        cycle: &Bound<'py, PyAny>,
        window: Option<usize>,
        mean_uncertainty: bool,
        extra_frames: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        score_cycle(py, &self.inner, &config(window, mean_uncertainty, extra_frames), cycle)
    }

    /// The NLL and log-VOL over every frame of `cycles` (`(T, J)` or `(N, T, J)`).
    #[pyo3(signature = (cycles, *, window = None, mean_uncertainty = true, extra_frames = 0))]
    fn metrics(
        &self,
        py: Python<'_>,
        cycles: &Bound<'_, PyAny>,
        window: Option<usize>,
        mean_uncertainty: bool,
        extra_frames: usize,
    ) -> PyResult<PyMetrics> {
        metrics(py, &self.inner, &config(window, mean_uncertainty, extra_frames), cycles)
    }

    /// The mean per-frame negative log-likelihood of `cycles`.
    #[pyo3(signature = (cycles, *, window = None, mean_uncertainty = true, extra_frames = 0))]
    fn nll(
        &self,
        py: Python<'_>,
        cycles: &Bound<'_, PyAny>,
        window: Option<usize>,
        mean_uncertainty: bool,
        extra_frames: usize,
    ) -> PyResult<f64> {
        Ok(self.metrics(py, cycles, window, mean_uncertainty, extra_frames)?.nll)
    }

    /// The mean per-frame `½ log|Σ̂_t|` (log-VOL) of `cycles`.
    #[pyo3(signature = (cycles, *, window = None, mean_uncertainty = true, extra_frames = 0))]
    fn log_vol(
        &self,
        py: Python<'_>,
        cycles: &Bound<'_, PyAny>,
        window: Option<usize>,
        mean_uncertainty: bool,
        extra_frames: usize,
    ) -> PyResult<f64> {
        Ok(self.metrics(py, cycles, window, mean_uncertainty, extra_frames)?.log_vol)
    }

    fn __repr__(&self) -> String {
        let h = self.inner.hyperparameters();
        format!(
            "Mvgp(family={:?}, length_scale={}, noise_variance={}, frames={}, joints={})",
            family_name(self.inner.family()),
            h.length_scale,
            h.noise_variance,
            self.inner.frames(),
            self.inner.joints()
        )
    }
}

/// The profiled log-likelihood of replications `(N, T, J)` centred on their mean, at
/// `(ℓ, σ²)`, with `Σ̂(θ)` and the gradient in `(log ℓ, log σ²)`.
#[pyfunction]
#[pyo3(signature = (residuals, length_scale, noise_variance, *, family = "se", step = 1.0, method = "auto"))]
pub fn profiled_log_likelihood<'py>(
    py: Python<'py>,
    residuals: &Bound<'py, PyAny>,
    length_scale: f64,
    noise_variance: f64,
    family: &str,
    step: f64,
    method: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let (family, method) = (self::family(family)?, self::method(method)?);
    let reps = arrays::replications(residuals, "residuals")?;
    let hyper = Hyperparameters { length_scale, noise_variance };
    let p = py
        .detach(|| {
            let data = Centered::empirical(&reps)?;
            vistr_gp::profiled_log_likelihood_with(&data, family, step, hyper, &JitterPolicy::default(), method)
        })
        .map_err(vistr_error)?;
    let d = PyDict::new(py);
    d.set_item("log_likelihood", p.log_likelihood)?;
    d.set_item("sigma", arrays::mat_to_numpy(py, p.sigma.as_ref()))?;
    d.set_item("gradient", arrays::vec_to_numpy(py, &p.gradient))?;
    d.set_item("jitter", p.jitter)?;
    d.set_item("method", method_name(p.method))?;
    Ok(d)
}

/// The per-frame alarm threshold: the `1 − α` quantile of `χ²_J`.
#[pyfunction]
pub fn chi2_threshold(alpha: f64, joints: usize) -> PyResult<f64> {
    vistr_gp::chi2_threshold(alpha, joints).map_err(vistr_error)
}
