//! The caller's choices for an import.

use crate::{ImportError, MAX_HEIGHT_M};

/// The caller's choices: what the rules cannot read from the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImportOptions {
    /// The height of a building with neither a usable `height` nor
    /// `building:levels` tag, metres, in `(0, MAX_HEIGHT_M]`. Fixed, not
    /// drawn, so an import is a pure function of its inputs; the default is
    /// 9 m, three storeys of 3 m, a common residential block.
    pub default_height_m: f64,
    /// The height of one storey for `building:levels`, metres, in `(0, 100]`.
    /// Default 3 m.
    pub level_height_m: f64,
}

impl Default for ImportOptions {
    fn default() -> ImportOptions {
        ImportOptions {
            default_height_m: 9.0,
            level_height_m: 3.0,
        }
    }
}

impl ImportOptions {
    /// Refuses a NaN, non-positive or too large height.
    pub fn validate(&self) -> Result<(), ImportError> {
        for (field, value, max) in [
            ("default_height_m", self.default_height_m, MAX_HEIGHT_M),
            ("level_height_m", self.level_height_m, 100.0),
        ] {
            if !(value > 0.0 && value <= max) {
                return Err(ImportError::BadOption { field, value });
            }
        }
        Ok(())
    }
}
