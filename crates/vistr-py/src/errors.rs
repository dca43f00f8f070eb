//! Errors from the Rust crates as Python exceptions, with their messages.
//!
//! Every error a vistr crate returns becomes a [`VistrError`] (a `ValueError`: what was given
//! could not be fitted, read or resumed), except the file system's: a missing file is
//! `FileNotFoundError`, any other I/O failure `OSError`, both naming the file. Shapes and
//! dtypes refused at the boundary are plain `ValueError`s (`crate::arrays`).

use std::fmt::Display;

use pyo3::PyErr;
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};

create_exception!(
    _vistr,
    VistrError,
    PyValueError,
    "An error reported by vistr's Rust crates (a fit that failed, a damaged dataset, model or \
     checkpoint, a setting out of range); the message is theirs."
);

/// A Rust error as a [`VistrError`] carrying its message.
pub fn vistr_error(error: impl Display) -> PyErr {
    VistrError::new_err(error.to_string())
}

/// A `vistr_data` error: I/O failures as `OSError` (`FileNotFoundError` for a missing file),
/// the rest as [`VistrError`].
pub fn data_error(error: vistr_data::DataError) -> PyErr {
    match &error {
        vistr_data::DataError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(error.to_string())
        }
        vistr_data::DataError::Io { .. } => PyOSError::new_err(error.to_string()),
        _ => vistr_error(error),
    }
}

/// A `vistr_detect` error, its data errors mapped as [`data_error`] does.
pub fn detect_error(error: vistr_detect::DetectError) -> PyErr {
    match error {
        vistr_detect::DetectError::Data(data) => data_error(data),
        other => vistr_error(other),
    }
}

/// Every problem a dataset reader found, in one [`VistrError`] (or one `OSError` when the
/// folder itself cannot be read).
pub fn dataset_errors(path: &std::path::Path, errors: Vec<vistr_data::DataError>) -> PyErr {
    if let [single] = errors.as_slice()
        && matches!(single, vistr_data::DataError::Io { .. })
    {
        return data_error(errors.into_iter().next().expect("one error"));
    }
    let list: Vec<String> = errors.iter().map(|e| format!("  {e}")).collect();
    vistr_error(format!("{} problem(s) in the dataset {}:\n{}", errors.len(), path.display(), list.join("\n")))
}
