//! The numpy boundary: what an array must be to come in, and how results go out.
//!
//! Inputs are checked in one place, each refusal a `ValueError` naming the argument, the
//! expected shape and what was given. Array-likes (lists) are converted with
//! `numpy.asarray`; an array that is not C-contiguous (Fortran-ordered, a strided view, a
//! transpose) is copied to C order first, so the values are always read in their logical
//! order, never transposed. Masks are bool or uint8 (any non-zero byte is foreground) and
//! are bit-packed 64 pixels at a time into `vistr_data::Mask`; real numbers are float64,
//! and integer or float32 arrays are converted to it.

use faer::{Mat, MatRef};
use numpy::ndarray::{Array2, Array3};
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayDescr, PyReadonlyArrayDyn, PyUntypedArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
use vistr_data::Mask;
use wide::u8x16;

/// One axis of an expected shape: its name in messages and, when known, its length.
#[derive(Clone, Copy, Debug)]
pub struct Axis(pub &'static str, pub Option<usize>);

impl Axis {
    /// An axis of any length.
    pub const fn any(name: &'static str) -> Self {
        Self(name, None)
    }

    /// An axis of exactly `len`.
    pub const fn of(name: &'static str, len: usize) -> Self {
        Self(name, Some(len))
    }
}

/// `(3, 4)`, `(3,)`: a shape as numpy prints it.
pub fn shape_text<T: ToString>(dims: impl IntoIterator<Item = T>) -> String {
    let dims: Vec<String> = dims.into_iter().map(|d| d.to_string()).collect();
    match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    }
}

/// The expected shape as text: `(T, 120, 160)`.
fn expected_text(axes: &[Axis]) -> String {
    shape_text(axes.iter().map(|a| a.1.map_or_else(|| a.0.to_string(), |n| n.to_string())))
}

/// Refuses a shape that is not `axes`.
fn check_shape(name: &str, what: &str, shape: &[usize], axes: &[Axis]) -> PyResult<()> {
    let fits = shape.len() == axes.len() && shape.iter().zip(axes).all(|(&n, a)| a.1.is_none_or(|want| want == n));
    if fits {
        return Ok(());
    }
    let mut message =
        format!("{name}: expected {what} of shape {}, got shape {}", expected_text(axes), shape_text(shape));
    if shape.len() == axes.len()
        && let Some((n, a)) = shape.iter().zip(axes).find(|(n, a)| a.1.is_some_and(|want| want != **n))
    {
        message.push_str(&format!(" ({} is {n}, expected {})", a.0, a.1.unwrap_or_default()));
    }
    Err(PyValueError::new_err(message))
}

/// `obj` as a numpy array (`numpy.asarray` for an array-like).
fn ndarray<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(array) = obj.cast::<PyUntypedArray>() {
        return Ok(array.clone());
    }
    let numpy = obj.py().import("numpy")?;
    let converted = numpy
        .call_method1("asarray", (obj,))
        .map_err(|e| PyValueError::new_err(format!("{name}: not convertible to a numpy array: {e}")))?;
    Ok(converted.cast_into::<PyUntypedArray>()?)
}

/// `array`, copied to C order if it is not C-contiguous (never read transposed).
fn c_ordered<'py>(array: Bound<'py, PyUntypedArray>) -> PyResult<Bound<'py, PyUntypedArray>> {
    if array.is_c_contiguous() {
        return Ok(array);
    }
    let numpy = array.py().import("numpy")?;
    Ok(numpy.call_method1("ascontiguousarray", (array,))?.cast_into::<PyUntypedArray>()?)
}

/// The dtype's name, for messages.
fn dtype_name(array: &Bound<'_, PyUntypedArray>) -> String {
    array.dtype().str().map_or_else(|_| "?".into(), |s| s.to_string())
}

/// A float64 array of shape `axes`, C-contiguous (converted from integers or float32).
///
/// # Errors
/// `ValueError` for another dtype (bool, complex, object, strings) or another shape.
pub fn floats<'py>(obj: &Bound<'py, PyAny>, name: &str, axes: &[Axis]) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(array) = obj.cast::<numpy::PyArrayDyn<f64>>()
        && array.is_c_contiguous()
        && check_shape(name, "a float array", array.shape(), axes).is_ok()
    {
        return Ok(array.readonly());
    }
    let py = obj.py();
    let what = "a float array";
    let mut array = ndarray(obj, name)?;
    let kind = array.dtype().kind();
    if !matches!(kind, b'f' | b'i' | b'u') {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {what} of shape {}, got dtype {}",
            expected_text(axes),
            dtype_name(&array)
        )));
    }
    check_shape(name, what, array.shape(), axes)?;
    if !array.dtype().is_equiv_to(&numpy::dtype::<f64>(py)) {
        let f64_dtype = numpy::dtype::<f64>(py);
        array = array.call_method1("astype", (f64_dtype,))?.cast_into::<PyUntypedArray>()?;
    }
    let array = c_ordered(array)?;
    Ok(array.cast_into::<numpy::PyArrayDyn<f64>>()?.readonly())
}

/// A float64 vector of `len` values (`axis` names it in messages).
pub fn vector(obj: &Bound<'_, PyAny>, name: &str, axis: Axis) -> PyResult<Vec<f64>> {
    Ok(floats(obj, name, &[axis])?.as_slice()?.to_vec())
}

/// A float64 matrix as a faer `Mat` (`rows x cols`).
pub fn matrix(obj: &Bound<'_, PyAny>, name: &str, rows: Axis, cols: Axis) -> PyResult<Mat<f64>> {
    let array = floats(obj, name, &[rows, cols])?;
    let shape = array.shape().to_vec();
    let data = array.as_slice()?;
    Ok(Mat::from_fn(shape[0], shape[1], |r, c| data[r * shape[1] + c]))
}

/// A float64 matrix as rows: `(rows, cols, row-major values)`.
pub fn rows(obj: &Bound<'_, PyAny>, name: &str, rows: Axis, cols: Axis) -> PyResult<(usize, usize, Vec<f64>)> {
    let array = floats(obj, name, &[rows, cols])?;
    let shape = array.shape().to_vec();
    Ok((shape[0], shape[1], array.as_slice()?.to_vec()))
}

/// The items of a sequence of arrays (a list, a tuple, or an array's first axis).
pub fn items<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Vec<Bound<'py, PyAny>>> {
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() || obj.cast::<PyUntypedArray>().is_ok() {
        return obj.try_iter()?.collect();
    }
    Err(PyValueError::new_err(format!("{name}: expected a list of arrays, got {}", obj.get_type().name()?)))
}

/// Replications of a `T x J` process: an array of shape `(N, T, J)`, or a list of `N`
/// arrays of shape `(T, J)` (their lengths may differ where the model allows it).
pub fn replications(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Mat<f64>>> {
    if let Ok(array) = obj.cast::<PyUntypedArray>()
        && array.ndim() != 3
    {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a float array of shape (N, T, J) or a list of (T, J) arrays, got shape {}",
            shape_text(array.shape())
        )));
    }
    let items = items(obj, name)?;
    let mut joints = None;
    items
        .iter()
        .enumerate()
        .map(|(k, item)| {
            let label = format!("{name}[{k}]");
            let j = joints.map_or(Axis::any("J"), |j| Axis::of("J", j));
            let m = matrix(item, &label, Axis::any("T"), j)?;
            joints = Some(m.ncols());
            Ok(m)
        })
        .collect()
}

/// A mask array's pixels, C-contiguous: bool, or uint8 (non-zero is foreground).
pub enum Pixels<'py> {
    /// A bool array.
    Bool(numpy::PyReadonlyArrayDyn<'py, bool>),
    /// A uint8 array.
    Byte(numpy::PyReadonlyArrayDyn<'py, u8>),
}

/// The pixels of one or more masks, borrowed from their array.
pub struct MaskArray<'py> {
    pixels: Pixels<'py>,
    /// The array's shape: `(H, W)` or `(T, H, W)`.
    pub shape: Vec<usize>,
}

/// Masks given as an array of `axes` (`(H, W)` or `(T, H, W)`), bool or uint8.
///
/// # Errors
/// `ValueError` for another dtype or shape.
pub fn masks<'py>(obj: &Bound<'py, PyAny>, name: &str, axes: &[Axis]) -> PyResult<MaskArray<'py>> {
    // The common case first (a C-ordered bool or uint8 array of the right shape), with
    // one type check each: this runs once per pushed frame.
    if let Ok(array) = obj.cast::<numpy::PyArrayDyn<bool>>()
        && array.is_c_contiguous()
        && check_shape(name, "a bool or uint8 array", array.shape(), axes).is_ok()
    {
        return Ok(MaskArray { shape: array.shape().to_vec(), pixels: Pixels::Bool(array.readonly()) });
    }
    if let Ok(array) = obj.cast::<numpy::PyArrayDyn<u8>>()
        && array.is_c_contiguous()
        && check_shape(name, "a bool or uint8 array", array.shape(), axes).is_ok()
    {
        return Ok(MaskArray { shape: array.shape().to_vec(), pixels: Pixels::Byte(array.readonly()) });
    }
    let what = "a bool or uint8 array";
    let array = ndarray(obj, name)?;
    let py = obj.py();
    let dtype = array.dtype();
    let is = |d: Bound<'_, PyArrayDescr>| dtype.is_equiv_to(&d);
    let (boolean, byte) = (is(numpy::dtype::<bool>(py)), is(numpy::dtype::<u8>(py)));
    if !boolean && !byte {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {what} of shape {}, got dtype {}",
            expected_text(axes),
            dtype_name(&array)
        )));
    }
    check_shape(name, what, array.shape(), axes)?;
    let array = c_ordered(array)?;
    let shape = array.shape().to_vec();
    let pixels = if boolean {
        Pixels::Bool(array.cast_into::<numpy::PyArrayDyn<bool>>()?.readonly())
    } else {
        Pixels::Byte(array.cast_into::<numpy::PyArrayDyn<u8>>()?.readonly())
    };
    Ok(MaskArray { pixels, shape })
}

impl MaskArray<'_> {
    /// `(H, W)`: the last two axes.
    pub fn size(&self) -> (usize, usize) {
        let n = self.shape.len();
        (self.shape[n - 2], self.shape[n - 1])
    }

    /// The number of masks (1 for a 2-D array).
    pub fn frames(&self) -> usize {
        if self.shape.len() == 3 { self.shape[0] } else { 1 }
    }

    /// The pixels, as a slice safe to read without the GIL.
    pub fn slice(&self) -> PyResult<PixelSlice<'_>> {
        Ok(match &self.pixels {
            Pixels::Bool(a) => PixelSlice::Bool(a.as_slice()?),
            Pixels::Byte(a) => PixelSlice::Byte(a.as_slice()?),
        })
    }
}

/// The pixels of a mask array, C order.
#[derive(Clone, Copy)]
pub enum PixelSlice<'a> {
    /// Bool pixels.
    Bool(&'a [bool]),
    /// Byte pixels, non-zero foreground.
    Byte(&'a [u8]),
}

impl PixelSlice<'_> {
    /// Mask `k` of `height x width` pixels, bit-packed.
    pub fn mask(self, k: usize, height: usize, width: usize) -> Mask {
        let range = k * height * width..(k + 1) * height * width;
        match self {
            Self::Bool(p) => pack(&p[range], height, width),
            Self::Byte(p) => pack(&p[range], height, width),
        }
    }

    /// Every mask of `height x width` pixels, packed on all cores.
    pub fn all_masks(self, frames: usize, height: usize, width: usize) -> Vec<Mask> {
        use rayon::prelude::*;
        (0..frames).into_par_iter().map(|k| self.mask(k, height, width)).collect()
    }
}

/// A pixel of a mask array.
trait Pixel: Copy {
    /// The pixel's byte.
    fn byte(self) -> u8;
}

impl Pixel for bool {
    fn byte(self) -> u8 {
        u8::from(self)
    }
}

impl Pixel for u8 {
    fn byte(self) -> u8 {
        self
    }
}

/// Sixty-four pixels as one word, pixel `i` at bit `i`: four 16-byte compares with zero
/// and their byte masks (SSE2's `pcmpeqb` + `pmovmskb` through `wide`, which stays safe
/// and falls back to plain Rust off x86). A mask read from main memory then packs at the
/// speed of reading it (docs/performance.md).
#[inline]
fn word64<P: Pixel>(run: &[P; 64]) -> u64 {
    let (lanes, _) = run.as_chunks::<16>();
    lanes.iter().enumerate().fold(0, |word, (j, lane)| {
        let background = u8x16::new(lane.map(P::byte)).simd_eq(u8x16::ZERO).to_bitmask();
        word | u64::from(!background & 0xFFFF) << (16 * j)
    })
}

/// A row-major `height x width` buffer as a mask, 64 pixels per word (written once, not
/// zeroed first).
fn pack<P: Pixel>(pixels: &[P], height: usize, width: usize) -> Mask {
    let per_row = width.div_ceil(64);
    let mut words = Vec::with_capacity(height * per_row);
    if width > 0 {
        for row in pixels.chunks_exact(width) {
            let (full, tail) = row.as_chunks::<64>();
            words.extend(full.iter().map(word64));
            if !tail.is_empty() {
                words.push(tail.iter().enumerate().fold(0, |w, (i, p)| w | (u64::from(p.byte() != 0) << i)));
            }
        }
    }
    Mask::from_words(height, width, words)
}

/// A mask as a `(H, W)` bool array.
pub fn mask_to_numpy<'py>(py: Python<'py>, mask: &Mask) -> Bound<'py, PyArray2<bool>> {
    let (h, w) = (mask.height(), mask.width());
    let mut dense = Array2::from_elem((h, w), false);
    for (r, c) in mask.iter_ones() {
        dense[(r, c)] = true;
    }
    dense.into_pyarray(py)
}

/// Masks as a `(T, H, W)` bool array.
pub fn masks_to_numpy<'py>(py: Python<'py>, masks: &[Mask], height: usize, width: usize) -> Bound<'py, PyArray3<bool>> {
    let mut dense = Array3::from_elem((masks.len(), height, width), false);
    for (k, mask) in masks.iter().enumerate() {
        for (r, c) in mask.iter_ones() {
            dense[(k, r, c)] = true;
        }
    }
    dense.into_pyarray(py)
}

/// Row-major values as a `(rows, cols)` float64 array.
pub fn rows_to_numpy<'py>(py: Python<'py>, rows: usize, cols: usize, data: Vec<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((rows, cols), data).expect("rows x cols values").into_pyarray(py)
}

/// A faer matrix as a float64 array.
pub fn mat_to_numpy<'py>(py: Python<'py>, m: MatRef<'_, f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(r, c)| m[(r, c)]).into_pyarray(py)
}

/// Values as a float64 vector.
pub fn vec_to_numpy<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// Packs `mask` and unpacks it again: what the tests compare with numpy's `mask != 0`.
#[pyfunction]
pub fn _mask_roundtrip<'py>(py: Python<'py>, mask: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let array = masks(mask, "mask", &[Axis::any("H"), Axis::any("W")])?;
    let (h, w) = array.size();
    let packed = array.slice()?.mask(0, h, w);
    Ok(mask_to_numpy(py, &packed))
}
