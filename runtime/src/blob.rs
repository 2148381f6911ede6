//! Loading and validating a policy blob, zero-copy.
//!
//! Two views, after smoltcp's checked-packet pattern:
//!
//! - [`RawBlob::parse`] decodes the structure and locates the CRC, but
//!   checks nothing else. `tfdqn inspect` uses it to show a damaged blob.
//! - [`Blob::load`] does everything: structure, CRC, trailing bytes, then
//!   every semantic check the inference code relies on. A [`Blob`] that
//!   exists is safe to run: its accessors and [`Blob::q_values`] cannot
//!   index out of bounds or overflow.
//!
//! Both borrow the weights from the input bytes (flash, `include_bytes!`):
//! nothing is copied, nothing is allocated. Neither panics, whatever the bytes.

use crate::action::ActionSet;
use crate::error::{LayerField, LoadError};
use crate::format::{
    self, Activation, Body, Header, InputQuant, LayerKind, Layers, Metadata, QuantParams, CRC32,
    CRC_LEN, MAX_INPUT_SCALE, MIN_INPUT_SCALE,
};
use crate::limits::{MAX_ENVELOPE_VEHICLES, MAX_LAYERS, MAX_WIDTH};
use crate::observation::Contract;
use crate::quant::requant_params_valid;

fn postcard_error(err: postcard::Error, len: usize) -> LoadError {
    match err {
        postcard::Error::DeserializeUnexpectedEnd => LoadError::Truncated { len },
        _ => LoadError::Malformed,
    }
}

/// A blob whose structure decodes, with its CRC located but not judged.
#[derive(Clone, Debug, PartialEq)]
pub struct RawBlob<'a> {
    /// Every field, as stored.
    pub body: Body<'a, Layers<'a>>,
    /// Bytes covered by the CRC (everything before the trailer).
    pub body_len: usize,
    /// CRC stored in the trailer.
    pub stored_crc: u32,
    /// CRC computed over the first `body_len` bytes.
    pub computed_crc: u32,
    /// Bytes after the trailer.
    pub trailing: usize,
}

impl<'a> RawBlob<'a> {
    /// Decodes the structure: magic, version, every field, the CRC trailer.
    pub fn parse(bytes: &'a [u8]) -> Result<RawBlob<'a>, LoadError> {
        let len = bytes.len();
        let prefix = &bytes[..len.min(format::MAGIC.len())];
        if prefix != &format::MAGIC[..prefix.len()] {
            let mut found = [0u8; 4];
            found[..prefix.len()].copy_from_slice(prefix);
            return Err(LoadError::BadMagic { found });
        }
        // The header alone first, so a blob of another version is named as
        // such rather than failing somewhere in a layout it does not have.
        let (header, _) =
            postcard::take_from_bytes::<Header>(bytes).map_err(|e| postcard_error(e, len))?;
        if header.version != format::FORMAT_VERSION {
            return Err(LoadError::UnsupportedVersion {
                found: header.version,
                supported: format::FORMAT_VERSION,
            });
        }
        let (body, rest) = postcard::take_from_bytes::<Body<'a, Layers<'a>>>(bytes)
            .map_err(|e| postcard_error(e, len))?;
        let body_len = len - rest.len();
        let Some((trailer, after)) = rest.split_first_chunk::<CRC_LEN>() else {
            return Err(LoadError::Truncated { len });
        };
        Ok(RawBlob {
            body,
            body_len,
            stored_crc: u32::from_le_bytes(*trailer),
            computed_crc: CRC32.checksum(&bytes[..body_len]),
            trailing: after.len(),
        })
    }

    /// Whether the stored CRC matches the bytes.
    pub fn crc_ok(&self) -> bool {
        self.stored_crc == self.computed_crc
    }
}

/// One validated fully connected layer, its arrays borrowed from the blob.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DenseLayer<'a> {
    pub(crate) in_len: usize,
    pub(crate) out_len: usize,
    pub(crate) relu: bool,
    pub(crate) weights: &'a [u8],
    pub(crate) weight_scales: &'a [u8],
    pub(crate) bias: &'a [u8],
    pub(crate) multipliers: &'a [u8],
    pub(crate) shifts: &'a [u8],
    pub(crate) output: QuantParams,
    /// Whether every bias is at most [`MAX_DOT`] from the ends of the i32
    /// range, so `bias + dot` cannot overflow and needs no saturation
    /// (decided once, at load).
    pub(crate) bias_headroom: bool,
    /// Whether every shift is a right shift (`-31..=-1`), so each channel
    /// takes [`crate::quant::requantize_right`] with no test of its shift
    /// (decided once, at load).
    pub(crate) right_shifts: bool,
    /// Whether every bias is at most [`MAX_DOT`] inside `±2^30`, so
    /// `bias + dot` stays below `2^30` in magnitude and doubles without
    /// overflow: on the Cortex-M4F requantisation's high multiply is then one
    /// `SMMULR` ([`crate::quant::requantize_right_small`]; decided once, at
    /// load).
    pub(crate) small_sums: bool,
}

/// Largest `|dot product|` of a layer: `MAX_WIDTH` products of an int8
/// weight (at most 128) and a centred activation (at most 255).
pub(crate) const MAX_DOT: i32 = (MAX_WIDTH * 128 * 255) as i32;

// Both are only ever called on `chunks_exact(4)` items; the fallback keeps
// them total without a panic path.
fn le_i32(chunk: &[u8]) -> i32 {
    <[u8; 4]>::try_from(chunk).map_or(0, i32::from_le_bytes)
}

fn le_f32(chunk: &[u8]) -> f32 {
    <[u8; 4]>::try_from(chunk).map_or(0.0, f32::from_le_bytes)
}

impl<'a> DenseLayer<'a> {
    /// Number of inputs.
    pub fn in_len(&self) -> usize {
        self.in_len
    }

    /// Number of outputs (channels).
    pub fn out_len(&self) -> usize {
        self.out_len
    }

    /// Whether the output is clamped at its zero point (ReLU).
    pub fn relu(&self) -> bool {
        self.relu
    }

    /// Output quantisation (for the last layer, the Q-value scale).
    pub fn output(&self) -> QuantParams {
        self.output
    }

    /// Weight of input `i` in channel `c` (both in range, else `None`).
    pub fn weight(&self, c: usize, i: usize) -> Option<i8> {
        if i >= self.in_len {
            return None;
        }
        self.weights
            .get(c * self.in_len + i)
            .map(|&b| i8::from_le_bytes([b]))
    }

    /// The int8 weights, row-major by channel, as stored.
    pub fn weights(&self) -> impl Iterator<Item = i8> + 'a {
        self.weights.iter().map(|&b| i8::from_le_bytes([b]))
    }

    /// Per-channel weight scales.
    pub fn weight_scales(&self) -> impl Iterator<Item = f32> + 'a {
        self.weight_scales.chunks_exact(4).map(le_f32)
    }

    /// Per-channel int32 biases.
    pub fn biases(&self) -> impl Iterator<Item = i32> + 'a {
        self.bias.chunks_exact(4).map(le_i32)
    }

    /// Per-channel Q31 multipliers (empty for the last layer).
    pub fn multipliers(&self) -> impl Iterator<Item = i32> + 'a {
        self.multipliers.chunks_exact(4).map(le_i32)
    }

    /// Per-channel shifts (empty for the last layer).
    pub fn shifts(&self) -> impl Iterator<Item = i8> + 'a {
        self.shifts.iter().map(|&b| i8::from_le_bytes([b]))
    }

    /// Weights plus biases.
    pub fn param_count(&self) -> usize {
        self.in_len * self.out_len + self.out_len
    }

    /// Multiply-accumulates per inference.
    pub fn macs(&self) -> usize {
        self.in_len * self.out_len
    }
}

/// A validated policy blob, ready to decide.
#[derive(Clone, Debug, PartialEq)]
pub struct Blob<'a> {
    header: Header,
    contract: Contract,
    action_set: ActionSet,
    input: InputQuant<'a>,
    layers: heapless::Vec<DenseLayer<'a>, MAX_LAYERS>,
    metadata: Metadata<'a>,
    crc: u32,
    len: usize,
}

/// How far a stored multiplier and shift may be from the scales they stand
/// for, relative: `2^-20`. Encoding a real multiplier in Q31 is exact to
/// `2^-30` relative, and the scales are the f32 values the quantiser used.
const MULTIPLIER_TOLERANCE: f64 = 1.0 / (1u64 << 20) as f64;

fn scale_ok(s: f32) -> bool {
    s.is_normal() && s > 0.0
}

/// `2^e` for `e` in `-1022..=1023`, exactly (no libm on the target).
fn pow2(e: i32) -> f64 {
    f64::from_bits(((1023 + e) as u64) << 52)
}

/// Whether a Q31 multiplier and shift encode the real multiplier `expected`
/// as the quantiser would (`runtime::host::quantize_multiplier`): zero for
/// one below `2^-31`, saturated for one above `2^30`, else within
/// [`MULTIPLIER_TOLERANCE`]. Returns what they encode when they do not.
fn multiplier_matches(multiplier: i32, shift: i8, expected: f64) -> Result<(), f64> {
    if multiplier == 0 {
        return if expected < pow2(-31) {
            Ok(())
        } else {
            Err(0.0)
        };
    }
    let stored = f64::from(multiplier) * pow2(i32::from(shift) - 31);
    let saturated = multiplier == i32::MAX && shift == crate::quant::MAX_SHIFT;
    if (saturated && expected >= pow2(29))
        || ((stored - expected).abs() <= MULTIPLIER_TOLERANCE * expected)
    {
        Ok(())
    } else {
        Err(stored)
    }
}

/// Whether a `[min, max]` range is finite, ordered and at least `floor`.
fn range_ok(r: [f32; 2], floor: f32) -> bool {
    r[0].is_finite() && r[1].is_finite() && floor <= r[0] && r[0] <= r[1]
}

/// Checks the export gate's record and the training envelope.
fn check_metadata(m: &Metadata<'_>) -> Result<(), LoadError> {
    let g = m.gate;
    if g.agreeing > g.states || g.min_agreement_ppm > 1_000_000 {
        return Err(LoadError::BadGate {
            states: g.states,
            agreeing: g.agreeing,
            min_agreement_ppm: g.min_agreement_ppm,
        });
    }
    let e = m.envelope;
    let n = usize::from(e.n_vehicles);
    if !(1..=MAX_ENVELOPE_VEHICLES).contains(&n) {
        return Err(LoadError::BadEnvelope {
            field: "n_vehicles",
        });
    }
    if e.vehicles[n..]
        .iter()
        .any(|v| *v != format::TrainedVehicle::NONE)
    {
        return Err(LoadError::BadEnvelope { field: "vehicles" });
    }
    // Positive and physically plausible: a blob whose envelope says a
    // 3.4e38 m ceiling would have the firmware fly (and send) one.
    let plausible = |x: f32, max: f32| x.is_finite() && x > 0.0 && x <= max;
    for v in e.vehicles() {
        let checks: [(bool, &'static str); 6] = [
            (plausible(v.step_m, format::MAX_ENVELOPE_LENGTH_M), "step_m"),
            (
                plausible(v.h_min_m, format::MAX_ENVELOPE_HEIGHT_M),
                "h_min_m",
            ),
            (
                plausible(v.h_max_m, format::MAX_ENVELOPE_HEIGHT_M) && v.h_max_m > v.h_min_m,
                "h_max_m",
            ),
            (
                (2..=format::MAX_ENVELOPE_LEVELS).contains(&v.n_levels),
                "n_levels",
            ),
            (
                format::Footprint::from_wire(v.footprint).is_some(),
                "footprint",
            ),
            (plausible(v.fov_half_angle_deg, 89.9), "fov_half_angle_deg"),
        ];
        for (ok, field) in checks {
            if !ok {
                return Err(LoadError::BadEnvelope { field });
            }
        }
    }
    let checks = [
        (
            range_ok(e.side_m, f32::MIN_POSITIVE) && e.side_m[1] <= format::MAX_ENVELOPE_LENGTH_M,
            "side_m",
        ),
        (
            range_ok(e.target_speed, 0.0) && e.target_speed[1] <= format::MAX_ENVELOPE_LENGTH_M,
            "target_speed",
        ),
    ];
    for (ok, field) in checks {
        if !ok {
            return Err(LoadError::BadEnvelope { field });
        }
    }
    if e.buildings[0] > e.buildings[1] {
        return Err(LoadError::BadEnvelope { field: "buildings" });
    }
    Ok(())
}

fn check_len(
    layer: usize,
    field: LayerField,
    found: usize,
    expected: usize,
) -> Result<(), LoadError> {
    if found == expected {
        Ok(())
    } else {
        Err(LoadError::BufferLength {
            layer,
            field,
            expected,
            found,
        })
    }
}

impl<'a> Blob<'a> {
    /// Loads and validates a blob completely; see the module docs.
    pub fn load(bytes: &'a [u8]) -> Result<Blob<'a>, LoadError> {
        let raw = RawBlob::parse(bytes)?;
        if !raw.crc_ok() {
            return Err(LoadError::BadCrc {
                stored: raw.stored_crc,
                computed: raw.computed_crc,
            });
        }
        if raw.trailing != 0 {
            return Err(LoadError::TrailingBytes {
                count: raw.trailing,
            });
        }
        Blob::validate(raw, bytes.len())
    }

    fn validate(raw: RawBlob<'a>, len: usize) -> Result<Blob<'a>, LoadError> {
        let Body {
            header,
            input,
            layers,
            metadata,
        } = raw.body;
        let contract = Contract::from_id(header.spec_id).ok_or(LoadError::SpecMismatch {
            found: header.spec_id,
        })?;
        let obs_len = contract.len();
        if usize::from(header.obs_len) != obs_len {
            return Err(LoadError::ObsLenMismatch {
                found: usize::from(header.obs_len),
                expected: obs_len,
            });
        }
        let action_set =
            ActionSet::from_wire(header.action_set).ok_or(LoadError::UnknownActionSet {
                found: header.action_set,
            })?;
        check_len(0, LayerField::InputScales, input.scales.len(), 4 * obs_len)?;
        check_len(
            0,
            LayerField::InputZeroPoints,
            input.zero_points.len(),
            obs_len,
        )?;
        for (feature, scale) in input.scales.chunks_exact(4).map(le_f32).enumerate() {
            if !(scale_ok(scale) && (MIN_INPUT_SCALE..=MAX_INPUT_SCALE).contains(&scale)) {
                return Err(LoadError::BadInputScale { feature, scale });
            }
        }
        // Any zero point is legitimate: 127 is a feature never positive in
        // calibration (a short run's `target_dy`), -128 one never negative.
        check_metadata(&metadata)?;
        if layers.found == 0 {
            return Err(LoadError::NoLayers);
        }
        if layers.found > MAX_LAYERS {
            return Err(LoadError::TooManyLayers {
                found: layers.found,
                max: MAX_LAYERS,
            });
        }

        let n_layers = layers.kept.len();
        let mut fed = obs_len;
        // The scale of the layer's input: 1 for the first layer, whose
        // weight scales fold the input scales in (see `InputQuant`).
        let mut s_in = 1.0f32;
        let mut out = heapless::Vec::<DenseLayer<'a>, MAX_LAYERS>::new();
        for (idx, l) in layers.kept.iter().enumerate() {
            let last = idx + 1 == n_layers;
            if LayerKind::from_wire(l.kind) != Some(LayerKind::Dense) {
                return Err(LoadError::UnsupportedLayer {
                    layer: idx,
                    kind: l.kind,
                });
            }
            let activation =
                Activation::from_wire(l.activation).ok_or(LoadError::UnsupportedActivation {
                    layer: idx,
                    activation: l.activation,
                })?;
            if last && activation != Activation::Identity {
                return Err(LoadError::FinalActivation {
                    activation: l.activation,
                });
            }
            let (in_len, out_len) = (usize::from(l.in_len), usize::from(l.out_len));
            if in_len == 0 || out_len == 0 {
                return Err(LoadError::EmptyLayer { layer: idx });
            }
            for width in [in_len, out_len] {
                if width > MAX_WIDTH {
                    return Err(LoadError::TooWide {
                        layer: idx,
                        width,
                        max: MAX_WIDTH,
                    });
                }
            }
            if in_len != fed {
                return Err(LoadError::ShapeMismatch {
                    layer: idx,
                    expected: fed,
                    found: in_len,
                });
            }
            if last && out_len != action_set.len() {
                return Err(LoadError::OutputMismatch {
                    expected: action_set.len(),
                    found: out_len,
                });
            }
            let requant_channels = if last { 0 } else { out_len };
            check_len(idx, LayerField::Weights, l.weights.len(), in_len * out_len)?;
            check_len(
                idx,
                LayerField::WeightScales,
                l.weight_scales.len(),
                4 * out_len,
            )?;
            check_len(idx, LayerField::Bias, l.bias.len(), 4 * out_len)?;
            check_len(
                idx,
                LayerField::Multipliers,
                l.multipliers.len(),
                4 * requant_channels,
            )?;
            check_len(idx, LayerField::Shifts, l.shifts.len(), requant_channels)?;
            if !scale_ok(l.output.scale) {
                return Err(LoadError::BadOutputScale {
                    layer: idx,
                    scale: l.output.scale,
                });
            }
            let layer = DenseLayer {
                in_len,
                out_len,
                relu: activation == Activation::Relu,
                weights: l.weights,
                weight_scales: l.weight_scales,
                bias: l.bias,
                multipliers: l.multipliers,
                shifts: l.shifts,
                output: l.output,
                bias_headroom: false,
                right_shifts: l
                    .shifts
                    .iter()
                    .all(|&s| (-31..=-1).contains(&i8::from_le_bytes([s]))),
                small_sums: false,
            };
            let layer = DenseLayer {
                bias_headroom: layer
                    .biases()
                    .all(|b| (i32::MIN + MAX_DOT..=i32::MAX - MAX_DOT).contains(&b)),
                small_sums: layer
                    .biases()
                    .all(|b| (-(1 << 30) + 1 + MAX_DOT..=(1 << 30) - 1 - MAX_DOT).contains(&b)),
                ..layer
            };
            let first_scale = layer.weight_scales().next().unwrap_or(1.0);
            for (channel, scale) in layer.weight_scales().enumerate() {
                if !scale_ok(scale) {
                    return Err(LoadError::BadWeightScale {
                        layer: idx,
                        channel,
                        scale,
                    });
                }
                // Argmax over raw accumulators is argmax over Q only when
                // every channel shares one scale.
                if last && scale.to_bits() != first_scale.to_bits() {
                    return Err(LoadError::NonUniformOutputScale { channel });
                }
            }
            if last && l.output.zero_point != 0 {
                return Err(LoadError::OutputZeroPoint {
                    found: l.output.zero_point,
                });
            }
            if last {
                let expected = f64::from(s_in) * f64::from(first_scale);
                let found = f64::from(l.output.scale);
                if (found - expected).abs() > MULTIPLIER_TOLERANCE * expected {
                    return Err(LoadError::OutputScaleMismatch {
                        found: l.output.scale,
                        expected: expected as f32,
                    });
                }
            }
            for (channel, (m, s)) in layer.multipliers().zip(layer.shifts()).enumerate() {
                if !requant_params_valid(m, s) {
                    return Err(if m < 0 || (m != 0 && m < crate::quant::MIN_MULTIPLIER) {
                        LoadError::MultiplierOutOfRange {
                            layer: idx,
                            channel,
                            found: m,
                        }
                    } else {
                        LoadError::ShiftOutOfRange {
                            layer: idx,
                            channel,
                            found: s,
                        }
                    });
                }
            }
            for (channel, ((m, sh), sw)) in layer
                .multipliers()
                .zip(layer.shifts())
                .zip(layer.weight_scales())
                .enumerate()
            {
                let expected = f64::from(s_in) * f64::from(sw) / f64::from(layer.output.scale);
                if let Err(stored) = multiplier_matches(m, sh, expected) {
                    return Err(LoadError::MultiplierMismatch {
                        layer: idx,
                        channel,
                        stored: stored as f32,
                        expected: expected as f32,
                    });
                }
            }
            s_in = layer.output.scale;
            // Cannot fail: `kept` holds at most MAX_LAYERS.
            if out.push(layer).is_err() {
                return Err(LoadError::TooManyLayers {
                    found: layers.found,
                    max: MAX_LAYERS,
                });
            }
            fed = out_len;
        }
        Ok(Blob {
            header,
            contract,
            action_set,
            input,
            layers: out,
            metadata,
            crc: raw.stored_crc,
            len,
        })
    }

    /// The header as stored.
    pub fn header(&self) -> Header {
        self.header
    }

    /// The actions this network scores.
    pub fn action_set(&self) -> ActionSet {
        self.action_set
    }

    /// Quantisation of each observation feature, in feature order.
    pub fn input_quant(&self) -> impl Iterator<Item = QuantParams> + 'a {
        self.input
            .scales
            .chunks_exact(4)
            .zip(self.input.zero_points)
            .map(|(s, &zp)| QuantParams {
                scale: le_f32(s),
                zero_point: i8::from_le_bytes([zp]),
            })
    }

    /// The observation's scales (f32 little-endian) and zero points, as
    /// stored: the forward pass reads them in place.
    pub(crate) fn input_arrays(&self) -> InputQuant<'a> {
        self.input
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[DenseLayer<'a>] {
        &self.layers
    }

    /// Provenance.
    pub fn metadata(&self) -> Metadata<'a> {
        self.metadata
    }

    /// The observation contract its network reads: the first
    /// [`Contract::len`] features of an encoded observation.
    pub fn contract(&self) -> Contract {
        self.contract
    }

    /// The verified CRC.
    pub fn crc(&self) -> u32 {
        self.crc
    }

    /// Size of the blob, bytes.
    pub fn len_bytes(&self) -> usize {
        self.len
    }

    /// Weights plus biases over all layers.
    pub fn param_count(&self) -> usize {
        self.layers.iter().map(DenseLayer::param_count).sum()
    }

    /// Multiply-accumulates per decision.
    pub fn macs(&self) -> usize {
        self.layers.iter().map(DenseLayer::macs).sum()
    }
}
