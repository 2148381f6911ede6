//! The `.tfdet` detector blob, field by field.
//!
//! The same framing as the policy blob ([`crate::format`]): the postcard
//! encoding of [`DetectorBody`], then the CRC-32/ISO-HDLC of every byte
//! before it, little-endian; multi-byte arrays inside a layer are byte
//! slices of little-endian values, borrowed from flash as they are. Its
//! own magic ([`DETECTOR_MAGIC`]) keeps a detector from being loaded as a
//! policy and a policy as a detector; its layers are
//! [`LayerKind::Conv2d`](crate::format::LayerKind::Conv2d), a kind the
//! policy loader refuses.
//!
//! The input is fixed by the format, not stored: a camera pixel `p`
//! (0-255) is the int8 value `p - 128` at scale `1/255` ([`INPUT_SCALE`],
//! [`INPUT_ZERO_POINT`]), real `p / 255`.
//!
//! Compatibility: [`DETECTOR_FORMAT_VERSION`] changes whenever a field is
//! added, removed or reordered; the golden detector in
//! `runtime/tests/data/` pins the format.

use serde::{Deserialize, Serialize};

use crate::format::QuantParams;
use crate::limits::MAX_CONV_LAYERS;

/// The first four bytes of every detector blob.
pub const DETECTOR_MAGIC: [u8; 4] = *b"TFDV";

/// The detector format version this runtime reads and writes.
pub const DETECTOR_FORMAT_VERSION: u16 = 1;

/// The real value of one int8 step of the input: a pixel level.
pub const INPUT_SCALE: f32 = 1.0 / 255.0;

/// The int8 input value of a black pixel (real 0).
pub const INPUT_ZERO_POINT: i8 = -128;

/// What a detector blob says about itself before anything else.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DetectorHeader {
    /// Always [`DETECTOR_MAGIC`].
    pub magic: [u8; 4],
    /// Always [`DETECTOR_FORMAT_VERSION`] for blobs this runtime reads.
    pub version: u16,
}

/// One 2-D convolution: a `kernel x kernel` window at `stride`, padded
/// with the input's zero point (real 0) by `kernel / 2` on every side
/// ("same" padding), so the output side is `ceil(side / stride)`.
///
/// Tensors are channels-last (row, column, channel). The byte slices hold:
/// `weights` `out_ch * kernel * kernel * in_ch` int8 values, output channel
/// by output channel, each `[row][column][in_ch]`; `weight_scales`
/// `out_ch` f32; `bias` `out_ch` i32 at scale `s_in * s_w[c]`;
/// `multipliers` `out_ch` Q31 i32 and `shifts` `out_ch` i8, which
/// requantise the accumulator onto `output` (TFLM's per-channel scheme,
/// [`crate::quant::requantize`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvLayer<'a> {
    /// [`crate::format::LayerKind`] by position: always `Conv2d`.
    pub kind: u8,
    /// [`crate::format::Activation`] by position.
    pub activation: u8,
    /// Input channels.
    pub in_ch: u16,
    /// Output channels.
    pub out_ch: u16,
    /// Window side, pixels: 1 or 3.
    pub kernel: u8,
    /// Step between windows, pixels: 1 or 2.
    pub stride: u8,
    /// int8 weights.
    #[serde(borrow)]
    pub weights: &'a [u8],
    /// Per-channel weight scales, f32 little-endian.
    #[serde(borrow)]
    pub weight_scales: &'a [u8],
    /// Per-channel int32 biases, little-endian.
    #[serde(borrow)]
    pub bias: &'a [u8],
    /// Per-channel Q31 multipliers, i32 little-endian.
    #[serde(borrow)]
    pub multipliers: &'a [u8],
    /// Per-channel shifts, i8 (positive is a left shift).
    #[serde(borrow)]
    pub shifts: &'a [u8],
    /// Output quantisation.
    pub output: QuantParams,
}

/// Where a detector came from; never used to detect.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectorMetadata<'a> {
    /// Scenario whose rendered frames it was trained on.
    pub scenario: &'a str,
    /// Frames it was trained on.
    pub frames: u32,
    /// Name and version of the tool that wrote the blob.
    pub tool_version: &'a str,
}

/// Everything a detector blob holds, in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectorBody<'a, L> {
    /// Magic and version.
    pub header: DetectorHeader,
    /// Largest input side the network runs on, pixels (frames are
    /// resampled to at most this; it sizes the scratch buffer).
    pub max_side: u16,
    /// Ground metres a network pixel covers where the camera allows it:
    /// frames are resampled to this ground sampling distance, so a car is
    /// about the same size in pixels at every altitude
    /// ([`crate::detector::input_side`]).
    pub gsd_m: f32,
    /// The head's int8 level at and above which a cell holds a car.
    pub threshold: i8,
    /// Bytes of scratch a detection needs ([`crate::detector::Detector::scratch_len`]).
    pub scratch_len: u32,
    /// The convolutions, input first; the last has one output channel,
    /// the car logit of each cell, and no activation.
    pub layers: L,
    /// Provenance.
    #[serde(borrow)]
    pub metadata: DetectorMetadata<'a>,
}

/// The layers as decoded: up to [`MAX_CONV_LAYERS`] kept, all counted,
/// so a blob with too many is refused by name rather than as malformed.
pub type ConvLayers<'a> = crate::format::Counted<ConvLayer<'a>, MAX_CONV_LAYERS>;
