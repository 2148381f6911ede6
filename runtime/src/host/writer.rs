//! The blob writer: [`QuantNetwork::to_blob`] for the builder's networks,
//! [`write_blob`] for any body, valid or not.

use crate::blob::RawBlob;
use crate::format::{self, Body, Envelope, Gate, Header, InputQuant, Metadata, CRC32};
use crate::observation::Contract;

use super::QuantNetwork;

/// What a blob says about itself, written into its [`Metadata`].
#[derive(Clone, Debug, PartialEq)]
pub struct BlobMetadata {
    /// Scenario the network was trained on.
    pub scenario: String,
    /// Environment steps of training.
    pub training_steps: u64,
    /// Name and version of the writing tool.
    pub tool_version: String,
    /// The export gate's verdict ([`Gate::UNMEASURED`] until an export sets it).
    pub gate: Gate,
    /// The vehicle and worlds it was trained for.
    pub envelope: Envelope,
}

impl BlobMetadata {
    /// Metadata of a blob no export gate measured.
    pub fn new(
        scenario: &str,
        training_steps: u64,
        tool_version: &str,
        envelope: Envelope,
    ) -> BlobMetadata {
        BlobMetadata {
            scenario: scenario.to_owned(),
            training_steps,
            tool_version: tool_version.to_owned(),
            gate: Gate::UNMEASURED,
            envelope,
        }
    }

    /// The same with the export gate's verdict.
    pub fn with_gate(self, gate: Gate) -> BlobMetadata {
        BlobMetadata { gate, ..self }
    }
}

/// Serialises any body (valid or not) with its CRC: the one blob writer.
///
/// Tests use it directly to make blobs the builder never would.
pub fn write_blob(body: &Body<'_, &[format::Layer<'_>]>) -> Vec<u8> {
    // Serialising into a Vec cannot fail for these types.
    postcard::to_stdvec_crc32(body, CRC32.digest()).unwrap_or_default()
}

/// `raw`'s fields, changed by `mutate`, written again with a fresh CRC: how
/// tests craft blobs the builder never would (a valid CRC over nonsense).
pub fn rewrite<'a>(
    raw: &RawBlob<'a>,
    mutate: impl FnOnce(&mut Body<'a, Vec<format::Layer<'a>>>),
) -> Vec<u8> {
    let mut body = Body {
        header: raw.body.header,
        input: raw.body.input,
        layers: raw.body.layers.kept.to_vec(),
        metadata: raw.body.metadata,
    };
    mutate(&mut body);
    write_blob(&Body {
        header: body.header,
        input: body.input,
        layers: &body.layers[..],
        metadata: body.metadata,
    })
}

/// The byte arrays of one layer, owned, for [`format::Layer`] to borrow.
struct LayerBytes {
    weights: Vec<u8>,
    weight_scales: Vec<u8>,
    bias: Vec<u8>,
    multipliers: Vec<u8>,
    shifts: Vec<u8>,
}

impl QuantNetwork {
    /// The `.tfdqn` blob of this network.
    pub fn to_blob(&self, meta: &BlobMetadata) -> Vec<u8> {
        let bytes: Vec<LayerBytes> = self
            .layers
            .iter()
            .map(|l| LayerBytes {
                weights: l.weights.iter().map(|w| w.to_le_bytes()[0]).collect(),
                weight_scales: l
                    .weight_scales
                    .iter()
                    .flat_map(|s| s.to_le_bytes())
                    .collect(),
                bias: l.bias.iter().flat_map(|b| b.to_le_bytes()).collect(),
                multipliers: l.multipliers.iter().flat_map(|m| m.to_le_bytes()).collect(),
                shifts: l.shifts.iter().map(|s| s.to_le_bytes()[0]).collect(),
            })
            .collect();
        let input_scales: Vec<u8> = self
            .input
            .iter()
            .flat_map(|q| q.scale.to_le_bytes())
            .collect();
        let input_zps: Vec<u8> = self
            .input
            .iter()
            .map(|q| q.zero_point.to_le_bytes()[0])
            .collect();
        let layers: Vec<format::Layer<'_>> = self
            .layers
            .iter()
            .zip(&bytes)
            .map(|(l, b)| format::Layer {
                kind: format::LayerKind::Dense as u8,
                activation: if l.relu {
                    format::Activation::Relu
                } else {
                    format::Activation::Identity
                } as u8,
                in_len: l.in_len as u16,
                out_len: l.out_len as u16,
                weights: &b.weights,
                weight_scales: &b.weight_scales,
                bias: &b.bias,
                multipliers: &b.multipliers,
                shifts: &b.shifts,
                output: l.output,
            })
            .collect();
        write_blob(&Body {
            header: Header {
                magic: format::MAGIC,
                version: format::FORMAT_VERSION,
                // A network of no contract's width is written with id 0,
                // which no runtime loads (`check_float_shape` refuses one
                // on the way in).
                spec_id: self.contract().map_or(0, Contract::id),
                obs_len: self.input.len() as u16,
                action_set: self.action_set.to_wire(),
            },
            input: InputQuant {
                scales: &input_scales,
                zero_points: &input_zps,
            },
            layers: &layers,
            metadata: Metadata {
                scenario: &meta.scenario,
                training_steps: meta.training_steps,
                tool_version: &meta.tool_version,
                gate: meta.gate,
                envelope: meta.envelope,
            },
        })
    }
}
