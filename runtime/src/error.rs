//! Why a blob was refused.

use core::fmt;

/// Which per-channel array of a layer had the wrong length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum LayerField {
    /// The int8 weight matrix.
    Weights,
    /// The per-channel weight scales.
    WeightScales,
    /// The int32 biases.
    Bias,
    /// The Q31 multipliers.
    Multipliers,
    /// The observation's per-feature scales (reported as layer 0).
    InputScales,
    /// The observation's per-feature zero points (reported as layer 0).
    InputZeroPoints,
    /// The shifts.
    Shifts,
}

impl LayerField {
    /// The field's name in the format.
    pub fn name(self) -> &'static str {
        match self {
            LayerField::Weights => "weights",
            LayerField::WeightScales => "weight_scales",
            LayerField::Bias => "bias",
            LayerField::Multipliers => "multipliers",
            LayerField::Shifts => "shifts",
            LayerField::InputScales => "input scales",
            LayerField::InputZeroPoints => "input zero points",
        }
    }
}

/// A blob failed to load. Each variant names one check and the numbers it saw.
///
/// Layer and channel indices count from 0, the input layer first.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum LoadError {
    /// The bytes end before the structure does.
    Truncated {
        /// Length of the blob, bytes.
        len: usize,
    },
    /// The first four bytes are not `TFDQ`.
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
    /// postcard could not decode the structure (bad varint, bad UTF-8, ...).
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
    /// The blob was made for an observation contract this runtime does not
    /// fly (not one of [`crate::Contract::ALL`]).
    SpecMismatch {
        /// Contract id in the blob.
        found: u32,
    },
    /// The header's observation length is not its contract's
    /// ([`crate::Contract::len`]).
    ObsLenMismatch {
        /// Length in the blob.
        found: usize,
        /// Its contract's.
        expected: usize,
    },
    /// The action-set byte is not one this runtime knows.
    UnknownActionSet {
        /// The byte found.
        found: u8,
    },
    /// The blob has no layer.
    NoLayers,
    /// More layers than [`crate::MAX_LAYERS`].
    TooManyLayers {
        /// Layers in the blob.
        found: usize,
        /// [`crate::MAX_LAYERS`].
        max: usize,
    },
    /// A layer kind this runtime does not run.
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
    /// The last layer has an activation; its accumulators must be raw Q-values.
    FinalActivation {
        /// Activation byte found.
        activation: u8,
    },
    /// A layer has no inputs or no outputs.
    EmptyLayer {
        /// Layer index.
        layer: usize,
    },
    /// A layer is wider than [`crate::MAX_WIDTH`].
    TooWide {
        /// Layer index.
        layer: usize,
        /// Its input or output width.
        width: usize,
        /// [`crate::MAX_WIDTH`].
        max: usize,
    },
    /// A layer's input does not match what feeds it (the observation for layer 0).
    ShapeMismatch {
        /// Layer index.
        layer: usize,
        /// Width that feeds it.
        expected: usize,
        /// Its declared input width.
        found: usize,
    },
    /// The last layer's width is not the number of actions.
    OutputMismatch {
        /// Number of actions in the action set.
        expected: usize,
        /// Width of the last layer.
        found: usize,
    },
    /// A per-channel array has the wrong length.
    BufferLength {
        /// Layer index.
        layer: usize,
        /// Which array.
        field: LayerField,
        /// Length it must have, bytes.
        expected: usize,
        /// Length it has, bytes.
        found: usize,
    },
    /// An input feature's scale is not a normal positive number in
    /// [`crate::format::MIN_INPUT_SCALE`, `crate::format::MAX_INPUT_SCALE`]:
    /// finer, every feature value saturates the int8 grid; coarser, the
    /// whole feature range rounds to one or two steps.
    BadInputScale {
        /// Feature index.
        feature: usize,
        /// The scale found.
        scale: f32,
    },
    /// A layer's output scale is not a normal positive number.
    BadOutputScale {
        /// Layer index.
        layer: usize,
        /// The scale found.
        scale: f32,
    },
    /// A weight scale is not a normal positive number.
    BadWeightScale {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
        /// The scale found.
        scale: f32,
    },
    /// The last layer's weight scales differ, so its accumulators would not
    /// compare as Q-values.
    NonUniformOutputScale {
        /// First channel whose scale differs from channel 0's.
        channel: usize,
    },
    /// The last layer's output scale is not its input scale times its
    /// weight scale, so the Q-values it reports are not the network's.
    OutputScaleMismatch {
        /// The scale stored.
        found: f32,
        /// Input scale times weight scale.
        expected: f32,
    },
    /// A channel's multiplier and shift do not encode
    /// `input scale * weight scale / output scale`: the scales and the
    /// integer arithmetic describe different networks.
    MultiplierMismatch {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
        /// The real multiplier the stored multiplier and shift encode.
        stored: f32,
        /// The one the scales give.
        expected: f32,
    },
    /// The export gate's record is impossible (more agreeing states than
    /// states, or a bar above one).
    BadGate {
        /// States compared.
        states: u32,
        /// Agreeing states.
        agreeing: u32,
        /// The bar, parts per million.
        min_agreement_ppm: u32,
    },
    /// A field of the training envelope is out of its range (a length that
    /// is not positive and finite, a `[min, max]` out of order, an unknown
    /// footprint, fewer than two levels).
    BadEnvelope {
        /// The field, as named in [`crate::format::Envelope`].
        field: &'static str,
    },
    /// The last layer's output zero point is not 0.
    OutputZeroPoint {
        /// The zero point found.
        found: i8,
    },
    /// A Q31 multiplier is negative or below one half.
    MultiplierOutOfRange {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
        /// The multiplier found.
        found: i32,
    },
    /// A shift is outside `-31..=30`.
    ShiftOutOfRange {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
        /// The shift found.
        found: i8,
    },
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use LoadError::*;
        match *self {
            Truncated { len } => write!(f, "blob is truncated: {len} bytes end before the structure does"),
            BadMagic { found } => write!(f, "not a tfdqn policy blob: magic is {found:02x?}, expected \"TFDQ\""),
            UnsupportedVersion { found, supported } => {
                write!(f, "blob format version {found} is not supported (this runtime reads version {supported})")
            }
            Malformed => write!(f, "blob is malformed: its fields do not decode"),
            BadCrc { stored, computed } => {
                write!(f, "blob is corrupt: stored CRC {stored:#010x}, computed {computed:#010x}")
            }
            TrailingBytes { count } => write!(f, "blob has {count} unexpected bytes after its CRC"),
            SpecMismatch { found } => {
                write!(f, "blob was made for observation contract {found:#010x}; this runtime flies ")?;
                for (i, c) in crate::Contract::ALL.iter().enumerate() {
                    let sep = if i == 0 { "" } else { " and " };
                    write!(f, "{sep}{} ({:#010x})", c.name(), c.id())?;
                }
                Ok(())
            }
            ObsLenMismatch { found, expected } => {
                write!(f, "blob expects {found} observation features, its contract has {expected}")
            }
            UnknownActionSet { found } => write!(f, "unknown action set {found}"),
            NoLayers => write!(f, "blob has no layers"),
            TooManyLayers { found, max } => write!(f, "blob has {found} layers, this runtime holds at most {max}"),
            UnsupportedLayer { layer, kind } => write!(f, "layer {layer} has unsupported kind {kind}"),
            UnsupportedActivation { layer, activation } => {
                write!(f, "layer {layer} has unsupported activation {activation}")
            }
            FinalActivation { activation } => write!(
                f,
                "the last layer has activation {activation}; its outputs must be raw Q-values"
            ),
            EmptyLayer { layer } => write!(f, "layer {layer} has no inputs or no outputs"),
            TooWide { layer, width, max } => {
                write!(f, "layer {layer} is {width} wide, this runtime holds at most {max}")
            }
            ShapeMismatch { layer, expected, found } => write!(
                f,
                "layer {layer} takes {found} inputs but is fed {expected}"
            ),
            OutputMismatch { expected, found } => write!(
                f,
                "the last layer has {found} outputs but the action set has {expected} actions"
            ),
            BufferLength { layer, field, expected, found } => write!(
                f,
                "layer {layer} {} holds {found} bytes, expected {expected}",
                field.name()
            ),
            BadInputScale { feature, scale } => write!(
                f,
                "input feature {feature} scale {scale:e} is outside [{:e}, {}]",
                crate::format::MIN_INPUT_SCALE,
                crate::format::MAX_INPUT_SCALE
            ),
            BadOutputScale { layer, scale } => {
                write!(f, "layer {layer} output scale {scale:e} is not a normal positive number")
            }
            BadWeightScale { layer, channel, scale } => write!(
                f,
                "layer {layer} channel {channel} weight scale {scale:e} is not a normal positive number"
            ),
            OutputScaleMismatch { found, expected } => write!(
                f,
                "the last layer's output scale {found:e} is not its input times weight scale {expected:e}"
            ),
            MultiplierMismatch { layer, channel, stored, expected } => write!(
                f,
                "layer {layer} channel {channel} multiplier and shift encode {stored:e}, its scales give {expected:e}"
            ),
            BadGate { states, agreeing, min_agreement_ppm } => write!(
                f,
                "export gate record is impossible: {agreeing} of {states} states agree, bar {min_agreement_ppm} ppm"
            ),
            BadEnvelope { field } => write!(f, "training envelope field `{field}` is out of range"),
            NonUniformOutputScale { channel } => write!(
                f,
                "the last layer's channel {channel} has a different weight scale from channel 0"
            ),
            OutputZeroPoint { found } => write!(f, "the last layer's output zero point is {found}, expected 0"),
            MultiplierOutOfRange { layer, channel, found } => write!(
                f,
                "layer {layer} channel {channel} multiplier {found} is not 0 or in [2^30, 2^31)"
            ),
            ShiftOutOfRange { layer, channel, found } => write!(
                f,
                "layer {layer} channel {channel} shift {found} is outside -31..=30"
            ),
        }
    }
}

impl core::error::Error for LoadError {}
