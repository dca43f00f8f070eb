//! `vistr.Stream`: a detector's online stream, a frame (mask, reported angles, time) in
//! and its `FrameReport` out; many frames at once as numpy columns; checkpoints as bytes,
//! resumed exactly, and pickling through them.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use vistr_detect::{DetectorStream, FrameInput, FrameReport};

use crate::arrays::{self, Axis};
use crate::errors::detect_error;
use crate::handle::PyDetector;

/// The detector's verdict on one frame.
#[pyclass(module = "vistr._vistr", name = "FrameReport", frozen)]
pub struct PyFrameReport {
    inner: FrameReport,
}

/// Optional values as an array, or `None`.
fn optional<'py>(py: Python<'py>, values: Option<&Vec<f64>>) -> Option<Bound<'py, PyArray1<f64>>> {
    values.map(|v| arrays::vec_to_numpy(py, v))
}

#[pymethods]
impl PyFrameReport {
    /// The frame's index in the stream (lost frames count).
    #[getter]
    fn frame(&self) -> u64 {
        self.inner.frame
    }

    /// The cycle the frame was assigned to (0-based).
    #[getter]
    fn cycle(&self) -> u64 {
        self.inner.cycle
    }

    /// Where in the nominal cycle the frame is.
    #[getter]
    fn phase(&self) -> u64 {
        self.inner.phase
    }

    /// The tested statistic, `None` when the frame was not tested.
    #[getter]
    fn statistic(&self) -> Option<f64> {
        self.inner.statistic
    }

    /// The threshold in force.
    #[getter]
    fn threshold(&self) -> f64 {
        self.inner.threshold
    }

    /// Whether the frame raised an alarm (never on a degraded frame).
    #[getter]
    fn alarm(&self) -> bool {
        self.inner.alarm
    }

    /// Whether the frame could not be tested.
    #[getter]
    fn degraded(&self) -> bool {
        self.inner.degraded.is_some()
    }

    /// Why the frame was not tested, as a tag (`"empty_mask"`, `"camera_moved"`, ...), or `None`.
    #[getter]
    fn degraded_reason(&self) -> Option<&'static str> {
        self.inner.degraded.as_ref().map(|d| d.tag())
    }

    /// Why the frame was not tested, in words, or `None`.
    #[getter]
    fn degraded_message(&self) -> Option<String> {
        self.inner.degraded.as_ref().map(ToString::to_string)
    }

    /// Each joint's additive share of the statistic, `(J,)`, when tested.
    #[getter]
    fn contributions<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        optional(py, self.inner.contributions.as_ref())
    }

    /// The joint contributing most to the statistic, when tested.
    #[getter]
    fn top_joint(&self) -> Option<usize> {
        self.inner.top_joint()
    }

    /// The residual `reported − estimate` (radians), `(J,)`, when both were usable.
    #[getter]
    fn residual<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        optional(py, self.inner.residual.as_ref())
    }

    /// The vision estimate of the angles (radians), `(J,)`, when the mask was usable.
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        optional(py, self.inner.estimate.as_ref())
    }

    /// The residual's predictive mean (radians), `(J,)`, when tested.
    #[getter]
    fn predictive_mean<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        optional(py, self.inner.predictive_mean.as_ref())
    }

    /// The residual's predictive sd per joint (radians), `(J,)`, when tested.
    #[getter]
    fn predictive_sd<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        optional(py, self.inner.predictive_sd.as_ref())
    }

    /// `Ω̂_t` (the predictive covariance is `Ω̂_t Σ`), when tested.
    #[getter]
    fn omega(&self) -> Option<f64> {
        self.inner.omega
    }

    /// The image channel's statistic, when the detector has one and tested the frame.
    #[getter]
    fn image_statistic(&self) -> Option<f64> {
        self.inner.image_statistic
    }

    /// The image channel's threshold, when the detector has one.
    #[getter]
    fn image_threshold(&self) -> Option<f64> {
        self.inner.image_threshold
    }

    /// The shift (columns, rows) the camera's image is registered at.
    #[getter]
    fn camera_shift(&self) -> (i32, i32) {
        self.inner.camera_shift
    }

    /// Whether the camera has vouched for no frame for longer than the model's limit.
    #[getter]
    fn vision_lost(&self) -> bool {
        self.inner.vision_lost
    }

    fn __repr__(&self) -> String {
        let r = &self.inner;
        format!(
            "FrameReport(frame={}, phase={}, statistic={}, threshold={}, alarm={}, degraded_reason={})",
            r.frame,
            r.phase,
            r.statistic.map_or("None".into(), |s| s.to_string()),
            r.threshold,
            if r.alarm { "True" } else { "False" },
            r.degraded.as_ref().map_or("None".into(), |d| format!("{:?}", d.tag()))
        )
    }
}

/// A detector stream for one camera + controller pair.
#[pyclass(module = "vistr._vistr", name = "Stream")]
pub struct PyStream {
    inner: DetectorStream,
}

/// Continues a stream from a checkpoint's bytes on `detector` (what unpickling calls).
#[pyfunction]
pub fn _resume_stream(detector: &PyDetector, data: &[u8]) -> PyResult<PyStream> {
    Ok(PyStream::new(DetectorStream::resume(&detector.inner, data).map_err(detect_error)?))
}

/// Seconds per frame of the Rust stream's `push` alone on these frames, their masks packed
/// beforehand: the figure `push` from Python is compared with (benches/push.py).
#[pyfunction]
pub fn _rust_push_seconds(
    py: Python<'_>,
    detector: &PyDetector,
    masks: &Bound<'_, PyAny>,
    angles: &Bound<'_, PyAny>,
    times: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let info = detector.inner.info();
    let (h, w, j) = (info.height, info.width, info.joints.len());
    let array = arrays::masks(masks, "masks", &[Axis::any("T"), Axis::of("H", h), Axis::of("W", w)])?;
    let frames = array.frames();
    let angles = arrays::floats(angles, "angles", &[Axis::of("T", frames), Axis::of("J", j)])?;
    let times = arrays::floats(times, "times", &[Axis::of("T", frames)])?;
    let (pixels, angles, times) = (array.slice()?, angles.as_slice()?, times.as_slice()?);
    let masks = pixels.all_masks(frames, h, w);
    let mut stream = detector.inner.stream();
    Ok(py.detach(|| {
        let start = std::time::Instant::now();
        for (k, mask) in masks.iter().enumerate() {
            std::hint::black_box(stream.push(FrameInput {
                mask,
                reported: &angles[k * j..(k + 1) * j],
                time_s: times[k],
            }));
        }
        start.elapsed().as_secs_f64() / frames.max(1) as f64
    }))
}

impl PyStream {
    /// Wraps a stream.
    pub fn new(inner: DetectorStream) -> Self {
        Self { inner }
    }

    /// `(H, W, J)` of the detector.
    fn dims(&self) -> (usize, usize, usize) {
        let info = self.inner.detector().info();
        (info.height, info.width, info.joints.len())
    }
}

/// Per-frame columns of `push_many`.
#[derive(Default)]
struct Columns {
    frame: Vec<i64>,
    cycle: Vec<i64>,
    phase: Vec<i64>,
    statistic: Vec<f64>,
    threshold: Vec<f64>,
    alarm: Vec<bool>,
    degraded: Vec<bool>,
    reason: Vec<&'static str>,
    top_joint: Vec<i64>,
    camera_shift: Vec<i64>,
    vision_lost: Vec<bool>,
    omega: Vec<f64>,
    image_statistic: Vec<f64>,
    image_threshold: Vec<f64>,
    /// Row-major `(T, J)`: contributions, residual, estimate, predictive mean and sd.
    per_joint: [Vec<f64>; 5],
}

impl Columns {
    fn add(&mut self, r: &FrameReport, joints: usize) {
        let nan = f64::NAN;
        self.frame.push(r.frame as i64);
        self.cycle.push(r.cycle as i64);
        self.phase.push(r.phase as i64);
        self.statistic.push(r.statistic.unwrap_or(nan));
        self.threshold.push(r.threshold);
        self.alarm.push(r.alarm);
        self.degraded.push(r.degraded.is_some());
        self.reason.push(r.degraded.as_ref().map_or("", |d| d.tag()));
        self.top_joint.push(r.top_joint().map_or(-1, |j| j as i64));
        self.camera_shift.extend([i64::from(r.camera_shift.0), i64::from(r.camera_shift.1)]);
        self.vision_lost.push(r.vision_lost);
        self.omega.push(r.omega.unwrap_or(nan));
        self.image_statistic.push(r.image_statistic.unwrap_or(nan));
        self.image_threshold.push(r.image_threshold.unwrap_or(nan));
        let values = [&r.contributions, &r.residual, &r.estimate, &r.predictive_mean, &r.predictive_sd];
        for (column, v) in self.per_joint.iter_mut().zip(values) {
            match v {
                Some(v) if v.len() == joints => column.extend_from_slice(v),
                _ => column.extend(std::iter::repeat_n(nan, joints)),
            }
        }
    }

    fn into_dict(self, py: Python<'_>, joints: usize) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        let frames = self.frame.len();
        d.set_item("frame", self.frame.into_pyarray(py))?;
        d.set_item("cycle", self.cycle.into_pyarray(py))?;
        d.set_item("phase", self.phase.into_pyarray(py))?;
        d.set_item("statistic", self.statistic.into_pyarray(py))?;
        d.set_item("threshold", self.threshold.into_pyarray(py))?;
        d.set_item("alarm", self.alarm.into_pyarray(py))?;
        d.set_item("degraded", self.degraded.into_pyarray(py))?;
        let numpy = py.import("numpy")?;
        let reasons = numpy.call_method1("array", (self.reason, "U"))?;
        d.set_item("degraded_reason", reasons)?;
        d.set_item("top_joint", self.top_joint.into_pyarray(py))?;
        let shift = Array2::from_shape_vec((frames, 2), self.camera_shift).expect("two values a frame");
        d.set_item("camera_shift", shift.into_pyarray(py))?;
        d.set_item("vision_lost", self.vision_lost.into_pyarray(py))?;
        d.set_item("omega", self.omega.into_pyarray(py))?;
        d.set_item("image_statistic", self.image_statistic.into_pyarray(py))?;
        d.set_item("image_threshold", self.image_threshold.into_pyarray(py))?;
        let names = ["contributions", "residual", "estimate", "predictive_mean", "predictive_sd"];
        for (name, values) in names.into_iter().zip(self.per_joint) {
            d.set_item(name, arrays::rows_to_numpy(py, frames, joints, values))?;
        }
        Ok(d)
    }
}

#[pymethods]
impl PyStream {
    /// Tests one frame: a mask `(H, W)` (bool or uint8), the reported angles `(J,)`
    /// (radians) and its timestamp (seconds, increasing).
    fn push(
        &mut self,
        py: Python<'_>,
        mask: &Bound<'_, PyAny>,
        angles: &Bound<'_, PyAny>,
        t: f64,
    ) -> PyResult<PyFrameReport> {
        let (h, w, j) = self.dims();
        let array = arrays::masks(mask, "mask", &[Axis::of("H", h), Axis::of("W", w)])?;
        let reported = arrays::vector(angles, "angles", Axis::of("J", j))?;
        let pixels = array.slice()?;
        let stream = &mut self.inner;
        let report = py.detach(|| {
            let mask = pixels.mask(0, h, w);
            stream.push(FrameInput { mask: &mask, reported: &reported, time_s: t })
        });
        Ok(PyFrameReport { inner: report })
    }

    /// Tests frames in order: masks `(T, H, W)`, angles `(T, J)`, times `(T,)`; one entry
    /// per frame in each returned array.
    fn push_many<'py>(
        &mut self,
        py: Python<'py>,
        masks: &Bound<'py, PyAny>,
        angles: &Bound<'py, PyAny>,
        times: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (h, w, j) = self.dims();
        let array = arrays::masks(masks, "masks", &[Axis::any("T"), Axis::of("H", h), Axis::of("W", w)])?;
        let frames = array.frames();
        let angles = arrays::floats(angles, "angles", &[Axis::of("T", frames), Axis::of("J", j)])?;
        let times = arrays::floats(times, "times", &[Axis::of("T", frames)])?;
        let (pixels, angles, times) = (array.slice()?, angles.as_slice()?, times.as_slice()?);
        let stream = &mut self.inner;
        let columns = py.detach(|| {
            let mut columns = Columns::default();
            for k in 0..frames {
                let mask = pixels.mask(k, h, w);
                let input = FrameInput { mask: &mask, reported: &angles[k * j..(k + 1) * j], time_s: times[k] };
                columns.add(&stream.push(input), j);
            }
            columns
        });
        columns.into_dict(py, j)
    }

    /// The stream's whole state, as the bytes of a checkpoint bound to its model.
    fn checkpoint<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = py.detach(|| self.inner.checkpoint()).map_err(detect_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Continues a stream from `checkpoint`'s bytes, on the detector it was taken on.
    #[staticmethod]
    fn resume(detector: &PyDetector, data: &[u8]) -> PyResult<Self> {
        _resume_stream(detector, data)
    }

    /// Writes the checkpoint to `path` (atomically).
    fn save_checkpoint(&self, path: std::path::PathBuf) -> PyResult<()> {
        self.inner.save_checkpoint(path).map_err(detect_error)
    }

    /// Resumes a stream from a checkpoint file.
    #[staticmethod]
    fn load_checkpoint(detector: &PyDetector, path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self::new(DetectorStream::load_checkpoint(&detector.inner, path).map_err(detect_error)?))
    }

    /// Pickled as its detector and checkpoint.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let rebuild = py.import("vistr._vistr")?.getattr("_resume_stream")?;
        let detector = Bound::new(py, PyDetector { inner: self.inner.detector().clone() })?;
        let args = PyTuple::new(py, [detector.into_any(), self.checkpoint(py)?.into_any()])?;
        PyTuple::new(py, [rebuild, args.into_any()])
    }

    /// The detector this stream runs on.
    #[getter]
    fn detector(&self) -> PyDetector {
        PyDetector { inner: self.inner.detector().clone() }
    }

    /// Frames seen so far, lost frames included.
    #[getter]
    fn frames(&self) -> u64 {
        self.inner.frames()
    }

    /// The shift (columns, rows) the camera's image is registered at.
    #[getter]
    fn camera_shift(&self) -> (i32, i32) {
        self.inner.camera_shift()
    }
}
