//! The one error type of this crate: every variant names the file, and the
//! line and column where they apply.

use std::io;
use std::path::PathBuf;

/// What went wrong while reading or writing a dataset or a model file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// The operating system refused a read or write.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },

    /// `dataset.json` is not valid JSON.
    #[error("{}:{line}:{column}: not valid JSON: {message}", path.display())]
    ManifestSyntax {
        /// The manifest.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },

    /// A manifest field is missing or has a value this format does not allow.
    #[error("{}: field `{field}`: {message}", path.display())]
    ManifestField {
        /// The manifest.
        path: PathBuf,
        /// The field, as a JSON path such as `runs[2].kind`.
        field: String,
        /// What is wrong with it.
        message: String,
    },

    /// A row or cell of `encoder.csv` or `truth.csv` is malformed.
    #[error("{}:{line}{}: {message}", path.display(), column.as_ref().map(|c| format!(": column `{c}`")).unwrap_or_default())]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line (the header is line 1).
        line: u64,
        /// The column's name, where one cell is at fault.
        column: Option<String>,
        /// What is wrong.
        message: String,
    },

    /// A mask file is missing, extra, misnamed, or not of the manifest's size.
    #[error("{}: {message}", path.display())]
    Mask {
        /// The mask file (or masks folder).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },

    /// A PNG file could not be decoded.
    #[error("{}: not a readable PNG: {message}", path.display())]
    Png {
        /// The PNG file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },

    /// A run's streams disagree, or its manifest entry does not fit its data.
    #[error("{}: {message}", path.display())]
    Run {
        /// The run folder or the file at fault.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },

    /// A frame handed to the writer does not fit the dataset.
    #[error("{}: frame {frame}: {message}", path.display())]
    InvalidFrame {
        /// The run folder being written.
        path: PathBuf,
        /// The frame number within the run.
        frame: usize,
        /// What is wrong.
        message: String,
    },

    /// A model file is truncated, corrupt, of another kind or of another version.
    #[error("{}: {message}", path.display())]
    ModelFile {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl DataError {
    /// Wraps an I/O error with the path it concerns.
    pub(crate) fn io(path: impl Into<PathBuf>, source: io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }

    /// A model-file error about bytes in memory, re-pointed at the file they were for.
    pub(crate) fn at(self, file: &std::path::Path) -> Self {
        match self {
            Self::ModelFile { message, .. } => Self::ModelFile { path: file.to_path_buf(), message },
            other => other,
        }
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;
