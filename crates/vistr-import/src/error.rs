//! The importer's error: every variant names its culprit (a file, a bag message, a line), so
//! that a refusal says where to look.

use std::path::PathBuf;

use vistr_data::DataError;

use crate::bag::BagError;

/// Why an import was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImportError {
    /// The bag could not be read.
    #[error(transparent)]
    Bag(#[from] BagError),

    /// A message of the bag could not be decoded or used.
    #[error("{}: topic {topic}, message {sequence}: {message}", file.display())]
    Message {
        /// The storage file the message came from.
        file: PathBuf,
        /// Its topic.
        topic: String,
        /// Its 0-based position within the topic.
        sequence: u64,
        /// What is wrong with it.
        message: String,
    },

    /// The run list (a sidecar file) or an option is wrong.
    #[error("{}: {message}", path.display())]
    Runs {
        /// The sidecar file, or the option's name for command-line options.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },

    /// An input file other than a bag (a mask, a controller log) is wrong.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Input {
        /// The file.
        path: PathBuf,
        /// The 1-based line, for text files.
        line: Option<u64>,
        /// What is wrong.
        message: String,
    },

    /// The dataset could not be written (or a mask could not be decoded).
    #[error(transparent)]
    Data(#[from] DataError),
}

impl ImportError {
    /// A refusal of one bag message.
    pub(crate) fn message(file: &std::path::Path, topic: &str, sequence: u64, message: impl Into<String>) -> Self {
        Self::Message { file: file.to_path_buf(), topic: topic.to_string(), sequence, message: message.into() }
    }

    /// A refusal of the run list or an option.
    pub(crate) fn runs(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Runs { path: path.into(), message: message.into() }
    }

    /// A refusal of an input file, at `line` when it has one.
    pub(crate) fn input(path: impl Into<PathBuf>, line: Option<u64>, message: impl Into<String>) -> Self {
        Self::Input { path: path.into(), line, message: message.into() }
    }
}

/// Results of this crate.
pub type Result<T, E = ImportError> = std::result::Result<T, E>;
