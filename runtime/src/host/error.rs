//! [`BuildError`]: why a float network could not be turned into a blob.

use core::fmt;

use crate::limits::{MAX_LAYERS, MAX_WIDTH};
use crate::observation::Contract;

/// Why a network could not be turned into a blob.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum BuildError {
    /// No calibration observations were given.
    EmptyCalibration,
    /// The network has no layers or more than [`MAX_LAYERS`].
    LayerCount {
        /// Layers in the network.
        found: usize,
    },
    /// A layer's input does not match what feeds it.
    ShapeMismatch {
        /// Layer index.
        layer: usize,
        /// Width that feeds it.
        expected: usize,
        /// Its input width.
        found: usize,
    },
    /// A layer is wider than [`MAX_WIDTH`] or has a zero width.
    BadWidth {
        /// Layer index.
        layer: usize,
        /// The width.
        width: usize,
    },
    /// The last layer's width is not the number of actions.
    OutputMismatch {
        /// Actions in the set.
        expected: usize,
        /// Width of the last layer.
        found: usize,
    },
    /// A weight, a bias or an activation is NaN or infinite.
    NonFinite {
        /// Layer index.
        layer: usize,
    },
    /// A layer's arrays do not have the lengths its shape says.
    BadArrays {
        /// Layer index.
        layer: usize,
    },
    /// Given ranges that are not one per feature and one per hidden layer.
    RangeCount {
        /// Input ranges given.
        input: usize,
        /// Hidden-layer ranges given.
        hidden: usize,
    },
    /// The first layer reads a number of features that is no observation
    /// contract's ([`Contract::len`]).
    InputWidth {
        /// Its input width.
        found: usize,
    },
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            BuildError::EmptyCalibration => write!(f, "no calibration observations"),
            BuildError::LayerCount { found } => {
                write!(
                    f,
                    "network has {found} layers, the runtime holds 1 to {MAX_LAYERS}"
                )
            }
            BuildError::ShapeMismatch {
                layer,
                expected,
                found,
            } => {
                write!(
                    f,
                    "layer {layer} takes {found} inputs but is fed {expected}"
                )
            }
            BuildError::BadWidth { layer, width } => {
                write!(f, "layer {layer} width {width} is outside 1..={MAX_WIDTH}")
            }
            BuildError::OutputMismatch { expected, found } => {
                write!(
                    f,
                    "last layer has {found} outputs, the action set has {expected}"
                )
            }
            BuildError::NonFinite { layer } => write!(f, "layer {layer} has a non-finite value"),
            BuildError::BadArrays { layer } => {
                write!(f, "layer {layer} arrays do not match its shape")
            }
            BuildError::RangeCount { input, hidden } => write!(
                f,
                "{input} input and {hidden} hidden-layer ranges given, \
                 the network needs one per input feature and one per hidden layer"
            ),
            BuildError::InputWidth { found } => {
                write!(
                    f,
                    "the network reads {found} features; an observation contract has "
                )?;
                for (i, c) in Contract::ALL.iter().enumerate() {
                    let sep = if i == 0 { "" } else { " or " };
                    write!(f, "{sep}{} ({})", c.len(), c.name())?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for BuildError {}
