//! Saving and loading fitted models through `vistr_data::model_file`.

use std::path::Path;

use faer::Mat;
use vistr_data::{StoredMatrix, model_file};

use crate::TrError;
use crate::error::StoredModelError;
use crate::model::{FitReport, Intercept, TensorRegression};

/// The model kind recorded in the file.
pub const MODEL_KIND: &str = "vistr-tr/tensor-regression";
/// The payload version (2: R bilinear terms). Files of version 1 (one term)
/// still load, as R = 1.
pub const MODEL_VERSION: u32 = 2;

/// The serialised form: the R terms' `B_h^r`, `B_w^r`, the intercept and the
/// compressed coefficients; everything else is derived on loading.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct StoredModel {
    height: usize,
    width: usize,
    /// R.
    terms: usize,
    /// `B_h^r` stacked by rows, RJ x H: rows `r J .. (r + 1) J` are term r's.
    b_h: StoredMatrix,
    /// `B_w^r` as rows, R x W.
    b_w: StoredMatrix,
    intercept: Vec<f64>,
    intercept_kind: Intercept,
    /// `[C_h^1 ... C_h^R]`, J x RP.
    c_h: StoredMatrix,
    /// `c^r` as rows, R x Q.
    c_w: StoredMatrix,
    report: FitReport,
}

// Serialised through the versioned stored form, and validated on the way in.
impl serde::Serialize for TensorRegression {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(&StoredModel::from(self.clone()), serializer)
    }
}

impl<'de> serde::Deserialize<'de> for TensorRegression {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let stored = <StoredModel as serde::Deserialize>::deserialize(deserializer)?;
        Self::try_from(stored).map_err(serde::de::Error::custom)
    }
}

impl From<TensorRegression> for StoredModel {
    fn from(model: TensorRegression) -> Self {
        let (terms, joints, height, width) = (model.terms, model.joints, model.height, model.width);
        let q = model.c_w.len() / terms;
        let stride = terms * joints;
        StoredModel {
            height,
            width,
            terms,
            // Row r J + j of the stack is B_h^r[j, :], at b_h_t[row * R J + r J + j].
            b_h: StoredMatrix::from_fn(stride, height, |rj, row| model.b_h_t[row * stride + rj]),
            b_w: StoredMatrix::new(terms, width, model.b_w),
            intercept: model.intercept,
            intercept_kind: model.intercept_kind,
            c_h: StoredMatrix::from_fn(model.c_h.nrows(), model.c_h.ncols(), |i, j| model.c_h[(i, j)]),
            c_w: StoredMatrix::new(terms, q, model.c_w),
            report: model.report,
        }
    }
}

/// Validates a stored payload: the error names what disagrees.
impl TryFrom<StoredModel> for TensorRegression {
    type Error = StoredModelError;

    fn try_from(s: StoredModel) -> Result<Self, StoredModelError> {
        let (terms, joints) = (s.terms, s.intercept.len());
        let (p, q) = (s.report.rank_h, s.report.rank_w);
        if terms == 0 || terms != s.report.terms {
            return Err(StoredModelError::TermCount { terms, reported: s.report.terms });
        }
        if s.b_h.rows() != terms * joints || s.b_h.cols() != s.height {
            let (rows, cols) = (s.b_h.rows(), s.b_h.cols());
            return Err(StoredModelError::BhShape { rows, cols, terms, joints, height: s.height });
        }
        if s.b_w.rows() != terms || s.b_w.cols() != s.width {
            return Err(StoredModelError::BwShape { rows: s.b_w.rows(), cols: s.b_w.cols(), terms, width: s.width });
        }
        if s.c_h.rows() != joints || s.c_h.cols() != terms * p || s.c_w.rows() != terms || s.c_w.cols() != q {
            return Err(StoredModelError::CoefficientShape {
                c_h_rows: s.c_h.rows(),
                c_h_cols: s.c_h.cols(),
                c_w_rows: s.c_w.rows(),
                c_w_cols: s.c_w.cols(),
                joints,
                terms,
                rank_h: p,
                rank_w: q,
            });
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if s.b_h.has_non_finite() || s.b_w.has_non_finite() || !finite(&s.intercept) {
            return Err(StoredModelError::NonFiniteCoefficients);
        }
        let stride = terms * joints;
        let b_h_t = (0..s.height * stride).map(|k| s.b_h.get(k % stride, k / stride)).collect();
        let c_h = Mat::from_fn(joints, s.c_h.cols(), |i, j| s.c_h.get(i, j));
        Ok(Self::from_coefficients(
            s.height,
            s.width,
            joints,
            terms,
            b_h_t,
            s.b_w.as_slice().to_vec(),
            s.intercept,
            s.intercept_kind,
            c_h,
            s.c_w.as_slice().to_vec(),
            s.report,
        ))
    }
}

/// The payload of version 1: one bilinear term.
#[derive(serde::Deserialize)]
struct StoredModelV1 {
    height: usize,
    width: usize,
    b_h: StoredMatrix,
    b_w: Vec<f64>,
    intercept: Vec<f64>,
    intercept_kind: Intercept,
    c_h: StoredMatrix,
    c_w: Vec<f64>,
    report: FitReportV1,
}

/// [`FitReport`] before it recorded R.
#[derive(serde::Deserialize)]
struct FitReportV1 {
    frames: usize,
    rank_h: usize,
    rank_w: usize,
    kept_share_h: f64,
    kept_share_w: f64,
    iterations: usize,
    converged: bool,
    objective: Vec<f64>,
}

impl From<StoredModelV1> for StoredModel {
    fn from(v1: StoredModelV1) -> Self {
        let r = v1.report;
        StoredModel {
            height: v1.height,
            width: v1.width,
            terms: 1,
            b_h: v1.b_h,
            b_w: StoredMatrix::new(1, v1.b_w.len(), v1.b_w),
            intercept: v1.intercept,
            intercept_kind: v1.intercept_kind,
            c_h: v1.c_h,
            c_w: StoredMatrix::new(1, v1.c_w.len(), v1.c_w),
            report: FitReport {
                frames: r.frames,
                rank_h: r.rank_h,
                rank_w: r.rank_w,
                terms: 1,
                kept_share_h: r.kept_share_h,
                kept_share_w: r.kept_share_w,
                iterations: r.iterations,
                converged: r.converged,
                objective: r.objective,
            },
        }
    }
}

impl TensorRegression {
    /// Saves the model (atomically: a temporary file renamed into place), at
    /// payload version [`MODEL_VERSION`].
    ///
    /// # Errors
    /// [`TrError::Data`] if the write fails.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), TrError> {
        Ok(model_file::save(path, MODEL_KIND, MODEL_VERSION, &StoredModel::from(self.clone()))?)
    }

    /// Loads a model saved by [`TensorRegression::save`], or a version 1 file
    /// (one term) as a model with R = 1.
    ///
    /// # Errors
    /// [`TrError::Data`] for a missing, damaged or foreign file, and
    /// [`TrError::CorruptModel`] for a payload whose sizes disagree or that
    /// holds non-finite coefficients.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, TrError> {
        let path = path.as_ref();
        let stored: StoredModel = match model_file::peek(path)? {
            (kind, 1) if kind == MODEL_KIND => model_file::load::<StoredModelV1>(path, MODEL_KIND, 1)?.into(),
            _ => model_file::load(path, MODEL_KIND, MODEL_VERSION)?,
        };
        Self::try_from(stored).map_err(|reason| TrError::CorruptModel { path: path.to_path_buf(), reason })
    }
}
