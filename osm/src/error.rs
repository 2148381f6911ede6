//! Why an import failed.
//!
//! Only what makes a city impossible is an error: unreadable bytes, a bad
//! window or options, too much data, no road. Everything the rules skip (a
//! broken way, a bowtie outline, a garbage height) is counted in the
//! [`crate::Report`] instead.

use std::fmt;

use base::input_file::InputFileError;

use crate::{Bbox, BboxError};

/// An import failed. Each variant names its cause and the input or window.
#[derive(Debug)]
#[non_exhaustive]
pub enum ImportError {
    /// The file could not be read (missing, not a regular file, over [`crate::MAX_FILE_BYTES`]).
    Input(InputFileError),
    /// The bytes are not a PBF file this importer reads (empty, truncated, corrupt, unsupported).
    Parse {
        /// The input: a file's path, or `in-memory bytes`.
        input: String,
        /// What the decoder found wrong.
        cause: String,
    },
    /// The window is invalid (the checks of [`Bbox::validate`]).
    Window(BboxError),
    /// An option is outside its documented range.
    BadOption {
        /// The option's field name.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// Near the window the file holds more than [`crate::MAX_KEPT_ELEMENTS`] nodes and way references.
    TooLarge {
        /// The input.
        input: String,
        /// The window.
        bbox: Bbox,
        /// The cap.
        max: usize,
    },
    /// No drivable road passes through the window.
    NoRoads {
        /// The window.
        bbox: Bbox,
    },
}

impl fmt::Display for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            // The operating system's words stay the `source`, as in `InputFileError`.
            ImportError::Input(e) => e.fmt(f),
            ImportError::Parse { input, cause } => {
                write!(
                    f,
                    "{input} is not a readable OpenStreetMap PBF file: {cause}"
                )
            }
            ImportError::Window(e) => write!(f, "invalid window: {e}"),
            ImportError::BadOption { field, value } => {
                write!(f, "import option {field} = {value} is out of range")
            }
            ImportError::TooLarge { input, bbox, max } => write!(
                f,
                "{input} holds more than {max} nodes and way references near the window {bbox}; \
                 cut a smaller extract first (for example `osmium extract -b`)"
            ),
            ImportError::NoRoads { bbox } => {
                write!(f, "no drivable road passes through the window {bbox}")
            }
        }
    }
}

impl std::error::Error for ImportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        // The inner errors' messages are in ours; their own causes follow.
        match self {
            ImportError::Input(e) => std::error::Error::source(e),
            _ => None,
        }
    }
}

impl From<InputFileError> for ImportError {
    fn from(e: InputFileError) -> ImportError {
        ImportError::Input(e)
    }
}

impl From<BboxError> for ImportError {
    fn from(e: BboxError) -> ImportError {
        ImportError::Window(e)
    }
}
