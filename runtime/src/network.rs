//! Integer inference: int8 activations, int8 per-channel weights, int32
//! accumulators, Q31 requantisation (the TFLM / CMSIS-NN scheme).
//!
//! One decision uses two stack buffers sized by [`MAX_WIDTH`] (the layer
//! output in int8, and its copy centred on the zero point in i16) and
//! nothing else. The decision is the argmax of the last layer's int32 accumulators,
//! ties to the lowest index; [`QValues`] also dequantises them for logs.

use crate::action::{Action, ActionMask};
use crate::blob::{Blob, DenseLayer};
use crate::limits::{MAX_ACTIONS, MAX_WIDTH};
use crate::observation::Observation;
use crate::quant::{multiply_by_quantized_multiplier, quantize_f32};

/// The last layer's accumulators: the quantised Q-values of one observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QValues {
    acc: [i32; MAX_ACTIONS],
    len: usize,
    scale: f32,
}

impl QValues {
    /// The int32 accumulators, one per action.
    pub fn raw(&self) -> &[i32] {
        &self.acc[..self.len.min(MAX_ACTIONS)]
    }

    /// Real value of one accumulator step (`s_in * s_w` of the last layer).
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// Index of the largest accumulator, ties to the lowest index.
    pub fn argmax(&self) -> usize {
        self.best_in(ActionMask::first(self.len)).unwrap_or(0)
    }

    /// The best action index allowed by `mask`, ties to the lowest index;
    /// `None` when the mask allows none of them.
    pub fn best_in(&self, mask: ActionMask) -> Option<usize> {
        let mut best: Option<(usize, i32)> = None;
        for (idx, &q) in self.raw().iter().enumerate() {
            if !mask.contains(idx) {
                continue;
            }
            // Strict `>` keeps the earlier index on ties.
            if best.is_none_or(|(_, b)| q > b) {
                best = Some((idx, q));
            }
        }
        best.map(|(idx, _)| idx)
    }

    /// Dequantised Q-value of action `idx`, for logging.
    pub fn dequantized(&self, idx: usize) -> Option<f32> {
        self.raw().get(idx).map(|&q| q as f32 * self.scale)
    }
}

/// Subtracts the input zero point once per layer, so the inner loop is a
/// plain i8 x i16 dot product that compilers vectorise.
fn center(input: &[i8], zero_point: i8, centered: &mut [i16; MAX_WIDTH]) {
    for (dst, &q) in centered.iter_mut().zip(input) {
        *dst = i16::from(q) - i16::from(zero_point);
    }
}

/// Quantises the observation feature by feature and centres it on the
/// per-feature zero points, ready for the first layer.
fn quantize_input(blob: &Blob<'_>, obs: &Observation, centered: &mut [i16; MAX_WIDTH]) {
    for ((dst, &x), qp) in centered
        .iter_mut()
        .zip(obs.0.iter())
        .zip(blob.input_quant())
    {
        let q = quantize_f32(x, qp.scale, qp.zero_point);
        *dst = i16::from(q) - i16::from(qp.zero_point);
    }
}

/// `sum w[i] * x[i]`. Cannot overflow: at most `MAX_WIDTH` terms of at most
/// `128 * 255` each.
#[inline]
fn dot(weights: &[u8], x: &[i16]) -> i32 {
    weights.iter().zip(x).fold(0i32, |acc, (&w, &x)| {
        acc + i32::from(i8::from_le_bytes([w])) * i32::from(x)
    })
}

/// A hidden layer: requantised, saturated, optionally clamped (ReLU) int8 out.
fn dense_requant(layer: &DenseLayer<'_>, centered: &[i16; MAX_WIDTH], output: &mut [i8]) {
    let x = &centered[..layer.in_len.min(MAX_WIDTH)];
    let zp_out = i32::from(layer.output.zero_point);
    let lo = if layer.relu {
        zp_out
    } else {
        i32::from(i8::MIN)
    };
    let rows = layer.weights.chunks_exact(layer.in_len.max(1));
    let params = layer
        .bias
        .chunks_exact(4)
        .zip(layer.multipliers.chunks_exact(4))
        .zip(layer.shifts.iter());
    for ((dst, row), ((bias, mult), &shift)) in output.iter_mut().zip(rows).zip(params) {
        let bias = i32::from_le_bytes([bias[0], bias[1], bias[2], bias[3]]);
        let mult = i32::from_le_bytes([mult[0], mult[1], mult[2], mult[3]]);
        let acc = bias.saturating_add(dot(row, x));
        let scaled = multiply_by_quantized_multiplier(acc, mult, i8::from_le_bytes([shift]));
        *dst = scaled.saturating_add(zp_out).clamp(lo, i32::from(i8::MAX)) as i8;
    }
}

/// The last layer: raw int32 accumulators.
fn dense_acc(layer: &DenseLayer<'_>, centered: &[i16; MAX_WIDTH], output: &mut [i32]) {
    let x = &centered[..layer.in_len.min(MAX_WIDTH)];
    let rows = layer.weights.chunks_exact(layer.in_len.max(1));
    for ((dst, row), bias) in output.iter_mut().zip(rows).zip(layer.bias.chunks_exact(4)) {
        let bias = i32::from_le_bytes([bias[0], bias[1], bias[2], bias[3]]);
        *dst = bias.saturating_add(dot(row, x));
    }
}

impl Blob<'_> {
    /// The quantised Q-values of `obs`: the whole integer forward pass.
    pub fn q_values(&self, obs: &Observation) -> QValues {
        let mut activations = [0i8; MAX_WIDTH];
        let mut centered = [0i16; MAX_WIDTH];
        let mut q = QValues {
            acc: [0; MAX_ACTIONS],
            len: self.action_set().len().min(MAX_ACTIONS),
            scale: 1.0,
        };

        // Each layer reads the centred i16 copy of its input, so one int8
        // buffer for its output is enough: no ping-pong pair.
        quantize_input(self, obs, &mut centered);
        let layers = self.layers();
        let Some((last, hidden)) = layers.split_last() else {
            return q;
        };
        for layer in hidden {
            let n_out = layer.out_len.min(MAX_WIDTH);
            dense_requant(layer, &centered, &mut activations[..n_out]);
            center(
                &activations[..n_out],
                layer.output.zero_point,
                &mut centered,
            );
        }
        dense_acc(last, &centered, &mut q.acc);
        q.scale = last.output.scale;
        q
    }

    /// The greedy action for `obs`: argmax of the Q-values, ties to the lowest index.
    pub fn decide(&self, obs: &Observation) -> Action {
        // The argmax is below the action-set length, so it always names an action.
        Action::from_index(self.q_values(obs).argmax()).unwrap_or(Action::North)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_ties_to_lowest_and_masks() {
        let q = QValues {
            acc: [3, 9, 9, -1, 9, 0, 100],
            len: 6,
            scale: 0.5,
        };
        assert_eq!(q.raw().len(), 6);
        assert_eq!(q.argmax(), 1, "index 6 is outside the set, 1 wins the tie");
        assert_eq!(
            q.best_in(ActionMask::first(6).without(Action::South)),
            Some(2)
        );
        assert_eq!(q.best_in(ActionMask::NONE), None);
        assert_eq!(q.dequantized(1), Some(4.5));
        assert_eq!(q.dequantized(6), None);
    }
}
