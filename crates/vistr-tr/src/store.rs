//! Saving and loading fitted models through `vistr_data::model_file`.

use std::path::Path;

use faer::Mat;
use vistr_data::{StoredMatrix, model_file};

use crate::TrError;
use crate::model::{FitReport, TensorRegression};
use crate::settings::Intercept;

/// The model kind recorded in the file.
pub const MODEL_KIND: &str = "vistr-tr/tensor-regression";
/// The payload version.
pub const MODEL_VERSION: u32 = 1;

/// The serialised form: `B_h`, `B_w`, the intercept and the compressed
/// coefficients; everything else is derived on loading.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct StoredModel {
    height: usize,
    width: usize,
    /// `B_h`, J x H.
    b_h: StoredMatrix,
    b_w: Vec<f64>,
    intercept: Vec<f64>,
    intercept_kind: Intercept,
    /// `C_h`, J x P.
    c_h: StoredMatrix,
    c_w: Vec<f64>,
    report: FitReport,
}

impl From<TensorRegression> for StoredModel {
    fn from(model: TensorRegression) -> Self {
        let b_h = model.b_h();
        StoredModel {
            height: model.height,
            width: model.width,
            b_h: StoredMatrix::from_fn(b_h.nrows(), b_h.ncols(), |i, j| b_h[(i, j)]),
            b_w: model.b_w,
            intercept: model.intercept,
            intercept_kind: model.intercept_kind,
            c_h: StoredMatrix::from_fn(model.c_h.nrows(), model.c_h.ncols(), |i, j| model.c_h[(i, j)]),
            c_w: model.c_w,
            report: model.report,
        }
    }
}

/// Validates a stored payload: the reason names what disagrees.
impl TryFrom<StoredModel> for TensorRegression {
    type Error = String;

    fn try_from(s: StoredModel) -> Result<Self, String> {
        let joints = s.b_h.rows();
        if s.b_h.cols() != s.height || s.b_w.len() != s.width || s.intercept.len() != joints {
            return Err(format!(
                "B_h is {} x {}, B_w has {} entries and b {} for {} x {} masks",
                s.b_h.rows(),
                s.b_h.cols(),
                s.b_w.len(),
                s.intercept.len(),
                s.height,
                s.width
            ));
        }
        if s.c_h.rows() != joints || s.c_h.cols() != s.report.rank_h || s.c_w.len() != s.report.rank_w {
            return Err(format!(
                "C_h is {} x {} and C_w has {} entries for J = {joints}, P = {}, Q = {}",
                s.c_h.rows(),
                s.c_h.cols(),
                s.c_w.len(),
                s.report.rank_h,
                s.report.rank_w
            ));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if s.b_h.has_non_finite() || !finite(&s.b_w) || !finite(&s.intercept) {
            return Err("non-finite coefficients".into());
        }
        let b_h_t =
            (0..s.height).flat_map(|r| (0..joints).map(move |j| (r, j))).map(|(r, j)| s.b_h.get(j, r)).collect();
        let c_h = Mat::from_fn(joints, s.c_h.cols(), |i, j| s.c_h.get(i, j));
        Ok(Self::from_coefficients(
            s.height,
            s.width,
            joints,
            b_h_t,
            s.b_w,
            s.intercept,
            s.intercept_kind,
            c_h,
            s.c_w,
            s.report,
        ))
    }
}

impl TensorRegression {
    /// Saves the model (atomically: a temporary file renamed into place).
    ///
    /// # Errors
    /// [`TrError::Data`] if the write fails.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), TrError> {
        Ok(model_file::save(path, MODEL_KIND, MODEL_VERSION, &StoredModel::from(self.clone()))?)
    }

    /// Loads a model saved by [`TensorRegression::save`].
    ///
    /// # Errors
    /// [`TrError::Data`] for a missing, damaged or foreign file, and
    /// [`TrError::CorruptModel`] for a payload whose sizes disagree or that
    /// holds non-finite coefficients.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, TrError> {
        let path = path.as_ref();
        let stored: StoredModel = model_file::load(path, MODEL_KIND, MODEL_VERSION)?;
        Self::try_from(stored).map_err(|reason| TrError::CorruptModel { path: path.to_path_buf(), reason })
    }
}
