//! The detector's settings from Python keywords: the flags of `vistr fit`, spelt as
//! keyword arguments (`paper=True`, `residuals="mvgp"`, `threshold="calibrated"`, ...),
//! combined as the command line combines them.

use pyo3::exceptions::{PyTypeError, PyUserWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vistr_data::MaskCleanup;
use vistr_detect::{
    Accumulation, BootstrapSettings, DetectorSettings, EstimatorSettings, GeneratorSettings, ImageChannelSettings,
    RECOMMENDED_TERMS, ResidualSettings, ResidualSource, ThresholdSettings,
};

/// The keywords every fit takes, as `vistr fit` names its flags.
pub const KEYWORDS: [&str; 16] = [
    "paper",
    "estimator",
    "terms",
    "residuals",
    "per_frame",
    "folds",
    "hold_out",
    "mewma",
    "cusum",
    "glr",
    "clean",
    "image",
    "alpha",
    "threshold",
    "confidence",
    "draws",
];

/// Takes `key` out of `kwargs`.
fn take<'py, T: FromPyObjectOwned<'py>>(kwargs: &Bound<'py, PyDict>, key: &str) -> PyResult<Option<T>> {
    match kwargs.get_item(key)? {
        Some(value) if !value.is_none() => {
            kwargs.del_item(key)?;
            value.extract::<T>().map(Some).map_err(|e| {
                let e: PyErr = e.into();
                PyTypeError::new_err(format!("{key}: {e}"))
            })
        }
        Some(_) => {
            kwargs.del_item(key)?;
            Ok(None)
        }
        None => Ok(None),
    }
}

/// Refuses two keywords given together.
fn exclusive(given: &[(&str, bool)]) -> PyResult<()> {
    let set: Vec<&str> = given.iter().filter(|(_, on)| *on).map(|(name, _)| *name).collect();
    if set.len() > 1 {
        return Err(PyValueError::new_err(format!("{} cannot be given together", set.join(" and "))));
    }
    Ok(())
}

/// `clean`: `"none"`, or a comma-separated list of `medianN`, `open`, `close`.
fn cleanup(text: &str) -> PyResult<MaskCleanup> {
    let mut cleanup = MaskCleanup::NONE;
    for step in text.split(',').map(str::trim) {
        match step {
            "none" => {}
            "open" => cleanup.open = true,
            "close" => cleanup.close = true,
            _ => {
                cleanup.median_frames =
                    step.strip_prefix("median").and_then(|n| n.parse::<usize>().ok()).ok_or_else(|| {
                        PyValueError::new_err(format!("clean: unknown step {step:?}: use medianN, open, close or none"))
                    })?;
            }
        }
    }
    cleanup.check().map_err(|e| PyValueError::new_err(format!("clean: {e}")))?;
    Ok(cleanup)
}

/// The state estimator asked for (its settings follow the mask width for the CNN).
#[derive(Clone, Copy, Debug)]
pub enum EstimatorChoice {
    /// The tensor regression with this many bilinear terms.
    TensorRegression(usize),
    /// The CNN baseline with its defaults for the mask width.
    #[cfg(feature = "cnn")]
    Cnn,
}

impl EstimatorChoice {
    /// Its settings for masks `width` pixels wide.
    pub fn settings(self, width: usize) -> EstimatorSettings {
        let _ = width; // only the CNN's settings follow it
        match self {
            Self::TensorRegression(terms) => EstimatorSettings::tensor_regression(terms),
            #[cfg(feature = "cnn")]
            Self::Cnn => EstimatorSettings::Cnn(vistr_cnn::CnnSettings::for_width(width)),
        }
    }
}

/// What a fit's keywords ask for.
pub struct FitRequest {
    /// The estimator (its settings need the mask width).
    pub estimator: EstimatorChoice,
    /// Everything else.
    pub settings: DetectorSettings,
}

impl FitRequest {
    /// The checked settings for masks `width` pixels wide.
    ///
    /// # Errors
    /// `VistrError` for a setting out of range.
    pub fn checked(&self, width: usize) -> PyResult<vistr_detect::CheckedDetectorSettings> {
        DetectorSettings { estimator: self.estimator.settings(width), ..self.settings.clone() }
            .check()
            .map_err(crate::errors::vistr_error)
    }
}

/// Reads the fit keywords from `kwargs` (what `vistr fit` does with its flags); an unknown
/// keyword is a `TypeError`. Warns, as the command line does, about a frame-indexed residual
/// model with an accumulated test.
pub fn fit_request(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<FitRequest> {
    let kwargs = match kwargs {
        Some(k) => k.copy()?,
        None => PyDict::new(py),
    };
    let paper = take::<bool>(&kwargs, "paper")?.unwrap_or(false);
    let estimator: String = take(&kwargs, "estimator")?.unwrap_or_else(|| "tr".into());
    let terms: Option<usize> = take(&kwargs, "terms")?;
    let residuals: Option<String> = take(&kwargs, "residuals")?;
    let per_frame = take::<bool>(&kwargs, "per_frame")?.unwrap_or(false);
    let folds: Option<usize> = take(&kwargs, "folds")?;
    let hold_out: Option<usize> = take(&kwargs, "hold_out")?;
    let mewma: Option<f64> = take(&kwargs, "mewma")?;
    let cusum: Option<f64> = take(&kwargs, "cusum")?;
    let glr: Option<usize> = take(&kwargs, "glr")?;
    let clean: Option<String> = take(&kwargs, "clean")?;
    let image = take::<bool>(&kwargs, "image")?.unwrap_or(false);
    let alpha = take::<f64>(&kwargs, "alpha")?.unwrap_or(0.005);
    let threshold: String = take(&kwargs, "threshold")?.unwrap_or_else(|| "bootstrap".into());
    let confidence: Option<f64> = take(&kwargs, "confidence")?;
    let draws: Option<usize> = take(&kwargs, "draws")?;
    if let Some((key, _)) = kwargs.iter().next() {
        return Err(PyTypeError::new_err(format!(
            "unexpected keyword argument {key}; a fit takes {}",
            KEYWORDS.join(", ")
        )));
    }

    let accumulated = [("mewma", mewma.is_some()), ("cusum", cusum.is_some()), ("glr", glr.is_some())];
    exclusive(&[accumulated[0], accumulated[1], accumulated[2], ("per_frame", per_frame)])?;
    exclusive(&[("folds", folds.is_some()), ("hold_out", hold_out.is_some())])?;
    if paper {
        for (name, given) in [
            ("residuals", residuals.is_some()),
            ("terms", terms.is_some()),
            ("per_frame", per_frame),
            ("mewma", mewma.is_some()),
            ("cusum", cusum.is_some()),
            ("glr", glr.is_some()),
            ("image", image),
        ] {
            if given {
                return Err(PyValueError::new_err(format!("paper=True fixes {name}: leave it out")));
            }
        }
    }
    let estimator = match estimator.as_str() {
        "tr" => EstimatorChoice::TensorRegression(terms.unwrap_or(if paper { 1 } else { RECOMMENDED_TERMS })),
        #[cfg(feature = "cnn")]
        "cnn" => EstimatorChoice::Cnn,
        other => {
            return Err(PyValueError::new_err(format!(
                "estimator = {other:?}: expected \"tr\" (tensor regression){}",
                if cfg!(feature = "cnn") { " or \"cnn\"" } else { "" }
            )));
        }
    };
    let base = if paper { DetectorSettings::paper() } else { DetectorSettings::default() };
    let image = image.then(ImageChannelSettings::default);
    let residuals = match (residuals.as_deref(), image) {
        (None, None) => base.residuals.clone(),
        (None | Some("phase"), image) => ResidualSettings::phase_with(image),
        (Some("mvgp"), None) => ResidualSettings::mvgp(),
        (Some("iid"), None) => ResidualSettings::Iid,
        (Some(other @ ("mvgp" | "iid")), Some(_)) => {
            return Err(PyValueError::new_err(format!(
                "image=True needs the phase-indexed residual model (the channel is indexed by the phase tracked \
                 from vision), not residuals={other:?}"
            )));
        }
        (Some(other), _) => {
            return Err(PyValueError::new_err(format!(
                "residuals = {other:?}: expected \"mvgp\", \"iid\" or \"phase\""
            )));
        }
    };
    let threshold = match threshold.as_str() {
        "bootstrap" => {
            let defaults = BootstrapSettings::default();
            let bootstrap = BootstrapSettings {
                confidence: confidence.unwrap_or(defaults.confidence),
                draws: draws.unwrap_or(defaults.draws),
                ..defaults
            };
            ThresholdSettings::Bootstrap { bootstrap, generator: GeneratorSettings::default() }
        }
        "calibrated" => ThresholdSettings::Calibrated,
        "chi2" => ThresholdSettings::Chi2,
        other => {
            return Err(PyValueError::new_err(format!(
                "threshold = {other:?}: expected \"bootstrap\", \"calibrated\" or \"chi2\""
            )));
        }
    };
    let settings = DetectorSettings {
        residual_source: match (folds, hold_out) {
            (Some(k), _) => Some(ResidualSource::CrossFit { folds: Some(k) }),
            (None, Some(n)) => Some(ResidualSource::HoldOut { runs: Some(n) }),
            (None, None) => None,
        },
        residuals,
        threshold,
        alpha,
        accumulation: match (mewma, cusum, glr, per_frame) {
            (Some(lambda), _, _, _) => Accumulation::Mewma { lambda },
            (None, Some(k), _, _) => Accumulation::Cusum { k },
            (None, None, Some(window), _) => Accumulation::Glr { window },
            (None, None, None, true) => Accumulation::PerFrame,
            (None, None, None, false) => base.accumulation,
        },
        cleanup: clean.as_deref().map(cleanup).transpose()?.unwrap_or(base.cleanup),
        ..base
    };
    if !matches!(settings.residuals, ResidualSettings::Phase { .. }) && settings.accumulation != Accumulation::PerFrame
    {
        // The command line's warning, measured in docs/detector.md.
        PyErr::warn(
            py,
            &py.get_type::<PyUserWarning>(),
            &std::ffi::CString::new(format!(
                "a frame-indexed residual model ({}) with an accumulated test broke its false-alarm rate on \
                 continuous multi-cycle streams (about 3x alpha on the paper preset): prefer residuals=\"phase\", \
                 or per_frame=True",
                settings.residuals.name()
            ))
            .expect("no NUL in the message"),
            1,
        )?;
    }
    Ok(FitRequest { estimator, settings })
}
