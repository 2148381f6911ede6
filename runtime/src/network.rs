//! Integer inference: int8 activations, int8 per-channel weights, int32
//! accumulators, Q31 requantisation (the TFLM / CMSIS-NN scheme).
//!
//! One decision uses two stack buffers sized by [`MAX_WIDTH`] (a layer's
//! input centred on its zero point in i16, and the layer's int32 dot
//! products) and nothing else. The decision is the argmax of the last layer's int32 accumulators,
//! ties to the lowest index; [`QValues`] also dequantises them for logs.

use crate::action::{Action, ActionMask};
use crate::blob::{Blob, DenseLayer};
use crate::limits::{MAX_ACTIONS, MAX_WIDTH};
use crate::observation::Observation;
use crate::quant::{quantize_f32, requantize};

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

/// Inputs per step of the dot-product kernel: two SSE registers of i16,
/// one of int8 weights.
const LANES: usize = 16;

/// Output channels per pass of the kernel, sharing each load of the input.
const ROWS: usize = 4;

// Every padded width still fits the activation buffers.
const _: () = assert!(MAX_WIDTH % LANES == 0);

/// `n` rounded up to whole kernel steps.
fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// One kernel step of one channel: `acc[j] += w[j] * x[j]` over `LANES`
/// inputs. Lane-wise i32 accumulators summed only at the end are what LLVM
/// turns into `pmaddwd` (sign-extending the weights with
/// `punpcklbw`/`psraw` on SSE2, `pmovsxbw` from SSE4.1).
#[inline(always)]
fn step(acc: &mut [i32; LANES], w: &[u8], x: &[i16]) {
    for ((a, &w), &x) in acc.iter_mut().zip(w).zip(x) {
        *a += i32::from(i8::from_le_bytes([w])) * i32::from(x);
    }
}

/// `sum_i w_r[i] * x[i]` for four rows of `x.len()` weights each.
#[inline(always)]
fn dot4(rows: [&[u8]; ROWS], x: &[i16]) -> [i32; ROWS] {
    let mut acc = [[0i32; LANES]; ROWS];
    let [r0, r1, r2, r3] = rows;
    let [a0, a1, a2, a3] = &mut acc;
    let steps = x
        .chunks_exact(LANES)
        .zip(r0.chunks_exact(LANES))
        .zip(r1.chunks_exact(LANES))
        .zip(r2.chunks_exact(LANES))
        .zip(r3.chunks_exact(LANES));
    for ((((x, w0), w1), w2), w3) in steps {
        step(a0, w0, x);
        step(a1, w1, x);
        step(a2, w2, x);
        step(a3, w3, x);
    }
    acc.map(|a| a.iter().sum())
}

/// `sum_i w[i] * x[i]`, vectorised over whole steps, the remainder scalar.
#[inline(always)]
fn dot1(w: &[u8], x: &[i16]) -> i32 {
    let mut acc = [0i32; LANES];
    let (wc, xc) = (w.chunks_exact(LANES), x.chunks_exact(LANES));
    let tail = wc
        .remainder()
        .iter()
        .zip(xc.remainder())
        .fold(0i32, |s, (&w, &x)| {
            s + i32::from(i8::from_le_bytes([w])) * i32::from(x)
        });
    for (w, x) in wc.zip(xc) {
        step(&mut acc, w, x);
    }
    acc.iter().sum::<i32>() + tail
}

/// The dot products of every output channel of `layer` with `x`, into
/// `acc[..out_len]`.
///
/// `x` is zero from `in_len` up to the padded width, so a row may be read
/// `padded(in_len)` bytes long: the bytes past its end are the next row's
/// first weights and multiply zeros. Only the last row of the array cannot
/// be read that far; it takes the exact-length path. Sums cannot overflow:
/// at most `MAX_WIDTH` products of at most `128 * 255` each, and int32
/// addition without overflow is associative, so the lane order gives the
/// reference's sums bit for bit.
fn dots(layer: &DenseLayer<'_>, x: &[i16; MAX_WIDTH], acc: &mut [i32; MAX_WIDTH]) {
    let (in_len, out_len) = (layer.in_len, layer.out_len.min(MAX_WIDTH));
    let span = padded(in_len).min(MAX_WIDTH);
    let xs = &x[..span];
    let row = |c: usize| layer.weights.get(c * in_len..c * in_len + span);
    // Four rows at a time, while the fourth can still be read `span` long.
    let mut rest = layer.weights;
    let mut c = 0;
    while c + ROWS <= out_len {
        let row_k = |k: usize| rest.get(k * in_len..k * in_len + span);
        let (Some(r0), Some(r1), Some(r2), Some(r3)) = (row_k(0), row_k(1), row_k(2), row_k(3))
        else {
            break;
        };
        let sums = dot4([r0, r1, r2, r3], xs);
        if let Some(dst) = acc.get_mut(c..c + ROWS) {
            dst.copy_from_slice(&sums);
        }
        rest = rest.get(ROWS * in_len..).unwrap_or(&[]);
        c += ROWS;
    }
    for (c, dst) in acc.iter_mut().enumerate().take(out_len).skip(c) {
        *dst = match row(c) {
            Some(w) => dot1(w, xs),
            None => {
                let exact = layer.weights.get(c * in_len..(c + 1) * in_len);
                dot1(exact.unwrap_or(&[]), &x[..in_len.min(MAX_WIDTH)])
            }
        };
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

/// A hidden layer: requantised, saturated, optionally clamped (ReLU) int8
/// out, written back into `x` already centred on the output zero point (the
/// next layer's input), zero up to the padded width.
fn dense_requant(layer: &DenseLayer<'_>, x: &mut [i16; MAX_WIDTH], acc: &mut [i32; MAX_WIDTH]) {
    dots(layer, x, acc);
    let zp_out = i32::from(layer.output.zero_point);
    let lo = if layer.relu {
        zp_out
    } else {
        i32::from(i8::MIN)
    };
    let params = layer
        .bias
        .chunks_exact(4)
        .zip(layer.multipliers.chunks_exact(4))
        .zip(layer.shifts.iter());
    // `clamp(scaled + zp, lo, 127) - zp` is `clamp(scaled, lo - zp, 127 - zp)`,
    // saturation included: the centred value the next layer reads, directly.
    let (lo, hi) = (lo - zp_out, i32::from(i8::MAX) - zp_out);
    for ((dst, &sum), ((bias, mult), &shift)) in x.iter_mut().zip(acc.iter()).zip(params) {
        let bias = i32::from_le_bytes([bias[0], bias[1], bias[2], bias[3]]);
        let mult = i32::from_le_bytes([mult[0], mult[1], mult[2], mult[3]]);
        let scaled = requantize(bias.saturating_add(sum), mult, i8::from_le_bytes([shift]));
        // In [-255, 255]: fits i16.
        *dst = scaled.max(lo).min(hi) as i16;
    }
    let n_out = layer.out_len.min(MAX_WIDTH);
    if let Some(pad) = x.get_mut(n_out..padded(n_out).min(MAX_WIDTH)) {
        pad.fill(0);
    }
}

/// The last layer: raw int32 accumulators.
fn dense_acc(
    layer: &DenseLayer<'_>,
    x: &[i16; MAX_WIDTH],
    acc: &mut [i32; MAX_WIDTH],
    output: &mut [i32],
) {
    dots(layer, x, acc);
    for ((dst, &sum), bias) in output
        .iter_mut()
        .zip(acc.iter())
        .zip(layer.bias.chunks_exact(4))
    {
        let bias = i32::from_le_bytes([bias[0], bias[1], bias[2], bias[3]]);
        *dst = bias.saturating_add(sum);
    }
}

impl Blob<'_> {
    /// The quantised Q-values of `obs`: the whole integer forward pass.
    pub fn q_values(&self, obs: &Observation) -> QValues {
        // The centred i16 input of the layer being computed, zero past its
        // width up to whole kernel steps, and that layer's dot products. A
        // hidden layer finishes reading its input before it writes its
        // output over it, so no int8 activation buffer is needed.
        let mut centered = [0i16; MAX_WIDTH];
        let mut acc = [0i32; MAX_WIDTH];
        let mut q = QValues {
            acc: [0; MAX_ACTIONS],
            len: self.action_set().len().min(MAX_ACTIONS),
            scale: 1.0,
        };

        quantize_input(self, obs, &mut centered);
        let layers = self.layers();
        let Some((last, hidden)) = layers.split_last() else {
            return q;
        };
        for layer in hidden {
            dense_requant(layer, &mut centered, &mut acc);
        }
        dense_acc(last, &centered, &mut acc, &mut q.acc);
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
