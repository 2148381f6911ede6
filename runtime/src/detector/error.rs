//! Why a detector blob was refused, and why a frame could not be run.

use core::fmt;

use crate::error::LayerField;

/// A detector blob failed to load. Each variant names one check and the
/// numbers it saw; layers count from 0, the input layer first.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum DetectorLoadError {
    /// The bytes end before the structure does.
    Truncated {
        /// Length of the blob, bytes.
        len: usize,
    },
    /// The first four bytes are not `TFDV`.
    BadMagic {
        /// The first four bytes found (zero-padded if shorter).
        found: [u8; 4],
    },
    /// The format version is not one this runtime reads.
    UnsupportedVersion {
        /// Version in the blob.
        found: u16,
        /// Version this runtime reads.
        supported: u16,
    },
    /// postcard could not decode the structure.
    Malformed,
    /// The CRC trailer does not match the bytes.
    BadCrc {
        /// CRC stored in the blob.
        stored: u32,
        /// CRC computed over the blob.
        computed: u32,
    },
    /// Bytes follow the CRC trailer.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// The largest input side is outside [`crate::limits::DETECTOR_SIDE_RANGE`].
    BadMaxSide {
        /// The side in the blob.
        found: u16,
    },
    /// The ground sampling distance is not a positive length under 100 m.
    BadGsd {
        /// The value in the blob.
        found: f32,
    },
    /// The blob has no layer.
    NoLayers,
    /// More layers than [`crate::limits::MAX_CONV_LAYERS`].
    TooManyLayers {
        /// Layers in the blob.
        found: usize,
        /// The limit.
        max: usize,
    },
    /// A layer kind other than `Conv2d`.
    UnsupportedLayer {
        /// Layer index.
        layer: usize,
        /// Kind byte found.
        kind: u8,
    },
    /// An activation this runtime does not know.
    UnsupportedActivation {
        /// Layer index.
        layer: usize,
        /// Activation byte found.
        activation: u8,
    },
    /// The last layer has an activation; it must give the raw logit.
    FinalActivation {
        /// Activation byte found.
        activation: u8,
    },
    /// A window side other than 1 or 3.
    BadKernel {
        /// Layer index.
        layer: usize,
        /// Side found.
        kernel: u8,
    },
    /// A stride other than 1 or 2.
    BadStride {
        /// Layer index.
        layer: usize,
        /// Stride found.
        stride: u8,
    },
    /// A layer's input channels are not what the layer before gives (1,
    /// the grayscale frame, for the first layer).
    ChannelMismatch {
        /// Layer index.
        layer: usize,
        /// Channels it is fed.
        expected: usize,
        /// Channels it reads.
        found: usize,
    },
    /// More channels than [`crate::limits::MAX_CONV_CHANNELS`], or none.
    BadChannels {
        /// Layer index.
        layer: usize,
        /// Output channels found.
        found: usize,
    },
    /// The last layer does not have exactly one output channel.
    HeadChannels {
        /// Its output channels.
        found: usize,
    },
    /// The strides multiply to a cell larger than [`crate::limits::MAX_CELL_PX`].
    CellTooLarge {
        /// The product of the strides.
        cell_px: usize,
    },
    /// A per-layer array has the wrong length.
    BufferLength {
        /// Layer index.
        layer: usize,
        /// Which array.
        field: LayerField,
        /// Bytes its shape needs.
        expected: usize,
        /// Bytes found.
        found: usize,
    },
    /// A weight scale is not positive and finite.
    BadWeightScale {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
    },
    /// A requantisation multiplier or shift is out of range.
    BadRequant {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
    },
    /// A layer's output scale is not positive and finite.
    BadOutputScale {
        /// Layer index.
        layer: usize,
    },
    /// The declared scratch size is not what the layers need.
    ScratchMismatch {
        /// Bytes the blob declares.
        declared: u32,
        /// Bytes its layers need at its largest input side.
        needed: usize,
    },
    /// A metadata string is longer than 255 bytes.
    BadMetadata,
}

impl fmt::Display for DetectorLoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use DetectorLoadError::*;
        match *self {
            Truncated { len } => write!(
                f,
                "detector blob is truncated: {len} bytes end before the structure does"
            ),
            BadMagic { found } => write!(
                f,
                "not a tfdqn detector blob: magic is {found:02x?}, expected \"TFDV\""
            ),
            UnsupportedVersion { found, supported } => {
                write!(f, "detector format version {found} is not supported (this runtime reads version {supported})")
            }
            Malformed => write!(f, "detector blob is malformed: its fields do not decode"),
            BadCrc { stored, computed } => {
                write!(f, "detector blob is corrupt: stored CRC {stored:#010x}, computed {computed:#010x}")
            }
            TrailingBytes { count } => write!(
                f,
                "detector blob has {count} unexpected bytes after its CRC"
            ),
            BadMaxSide { found } => {
                write!(f, "detector input side {found} is outside 8-256 pixels")
            }
            BadGsd { found } => write!(
                f,
                "detector ground sampling distance {found} m is not a positive length under 100 m"
            ),
            NoLayers => write!(f, "detector blob has no layers"),
            TooManyLayers { found, max } => write!(
                f,
                "detector blob has {found} layers, this runtime holds at most {max}"
            ),
            UnsupportedLayer { layer, kind } => write!(
                f,
                "detector layer {layer} has kind {kind}, not a convolution"
            ),
            UnsupportedActivation { layer, activation } => {
                write!(
                    f,
                    "detector layer {layer} has unsupported activation {activation}"
                )
            }
            FinalActivation { activation } => {
                write!(f, "the detector's last layer has activation {activation}; it must give the raw logit")
            }
            BadKernel { layer, kernel } => write!(
                f,
                "detector layer {layer} has a {kernel} pixel window; this runtime runs 1 and 3"
            ),
            BadStride { layer, stride } => write!(
                f,
                "detector layer {layer} has stride {stride}; this runtime runs 1 and 2"
            ),
            ChannelMismatch {
                layer,
                expected,
                found,
            } => {
                write!(
                    f,
                    "detector layer {layer} reads {found} channels but is fed {expected}"
                )
            }
            BadChannels { layer, found } => write!(
                f,
                "detector layer {layer} has {found} output channels, not 1 to 64"
            ),
            HeadChannels { found } => write!(
                f,
                "the detector's last layer has {found} output channels, not 1"
            ),
            CellTooLarge { cell_px } => write!(
                f,
                "the detector's strides make {cell_px} pixel cells, more than 32"
            ),
            BufferLength {
                layer,
                field,
                expected,
                found,
            } => write!(
                f,
                "detector layer {layer}: {} has {found} bytes, its shape needs {expected}",
                field.name()
            ),
            BadWeightScale { layer, channel } => {
                write!(f, "detector layer {layer} channel {channel}: weight scale is not positive and finite")
            }
            BadRequant { layer, channel } => {
                write!(f, "detector layer {layer} channel {channel}: requantisation multiplier or shift out of range")
            }
            BadOutputScale { layer } => write!(
                f,
                "detector layer {layer}: output scale is not positive and finite"
            ),
            ScratchMismatch { declared, needed } => {
                write!(
                    f,
                    "detector blob declares {declared} bytes of scratch, its layers need {needed}"
                )
            }
            BadMetadata => write!(f, "detector metadata strings are longer than 255 bytes"),
        }
    }
}

impl core::error::Error for DetectorLoadError {}

/// A frame the detector could not run on.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum DetectError {
    /// The scratch buffer is shorter than [`crate::detector::Detector::scratch_len`].
    ScratchTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// The frame is not `side x side` bytes, or its side is outside
    /// [`crate::limits::DETECTOR_SIDE_RANGE`].
    BadFrame {
        /// The side given.
        side: usize,
        /// Bytes given.
        len: usize,
    },
    /// The footprint's side is not a positive, finite length.
    BadFootprint,
}

impl fmt::Display for DetectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DetectError::ScratchTooSmall { needed, given } => {
                write!(f, "detector scratch has {given} bytes, it needs {needed}")
            }
            DetectError::BadFrame { side, len } => {
                write!(
                    f,
                    "a frame of side {side} (8-256) needs side x side bytes, got {len}"
                )
            }
            DetectError::BadFootprint => {
                write!(f, "the footprint's side is not a positive, finite length")
            }
        }
    }
}

impl core::error::Error for DetectError {}
