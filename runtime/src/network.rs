//! Integer inference: int8 activations, int8 per-channel weights, int32
//! accumulators, Q31 requantisation (the TFLM / CMSIS-NN scheme).
//!
//! One decision uses two stack buffers sized by [`MAX_WIDTH`] (a layer's
//! input centred on its zero point in i16, with one kernel step of zeros in
//! front, and the layer's int32 dot products) and nothing else. The
//! decision is the argmax of the last layer's int32 accumulators, ties to
//! the lowest index; [`QValues`] also dequantises them for logs.

use crate::action::{Action, ActionMask};
use crate::blob::{Blob, DenseLayer};
use crate::limits::{MAX_ACTIONS, MAX_WIDTH};
use crate::observation::Observation;
use crate::quant::{quantize_f32, requantize, requantize_right, requantize_right_small};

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

    /// Index of the largest accumulator, ties to the lowest index (0 when
    /// there are none). The same as `best_in` with every action allowed.
    pub fn argmax(&self) -> usize {
        let mut best: (usize, Option<i32>) = (0, None);
        for (idx, &q) in self.raw().iter().enumerate() {
            // Strict `>` keeps the earlier index on ties.
            if best.1.is_none_or(|b| q > b) {
                best = (idx, Some(q));
            }
        }
        best.0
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

    /// The best action allowed by `mask`, ties to the lowest index; `None`
    /// when the mask allows none of the scored actions.
    pub fn best_action_in(&self, mask: ActionMask) -> Option<Action> {
        self.best_in(mask).and_then(Action::from_index)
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
const _: () = assert!(MAX_WIDTH / LANES * LANES == MAX_WIDTH);

/// Zeros in front of a layer's input in [`Input`].
const LEAD: usize = LANES;

/// A layer's input, centred on its zero point, at `LEAD..LEAD + in_len`,
/// with zeros before it and after it up to a whole kernel step. Reading it
/// from `LEAD` gives the input padded at the end; reading it from
/// `LEAD - pad` gives it shifted right by `pad`, zeros first (see [`dots`]).
type Input = [i16; LEAD + MAX_WIDTH];

/// `n` rounded up to whole kernel steps.
fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// One kernel step of one channel: `acc[j] += w[j] * x[j]` over `LANES`
/// inputs. Lane-wise i32 accumulators summed only at the end are what LLVM
/// turns into `pmaddwd` (sign-extending the weights with
/// `punpcklbw`/`psraw` on SSE2, `pmovsxbw` from SSE4.1).
#[cfg(not(any(target_feature = "avx2", target_arch = "arm")))]
#[inline(always)]
fn step(acc: &mut [i32; LANES], w: &[u8], x: &[i16]) {
    for ((a, &w), &x) in acc.iter_mut().zip(w).zip(x) {
        *a += i32::from(i8::from_le_bytes([w])) * i32::from(x);
    }
}

/// `sum_i w_r[i] * x[i]` for four rows of `x.len()` weights each.
///
/// Two spellings of the same sums, because LLVM vectorises each well on
/// one kind of target only. Without AVX2 (the x86-64 baseline), lane-wise
/// accumulators over fixed steps: the SLP vectoriser makes `pmaddwd` of
/// them. With AVX2 that form is vectorised across the rows instead and is
/// slow, while four scalar sums over the elements are loop-vectorised to
/// `vpmovsxbd`/`vpmulld` at half an instruction per MAC. On Arm (the
/// Cortex-M4F) the lane-wise form's 64 accumulators spill from the 13
/// registers, and the four scalar sums took fewer instructions, bit for bit
/// the same (`runtime/mcu/check.sh`; runtime/README.md keeps the figures).
/// On the Cortex-M4F itself neither runs: `dsp`'s `SMLAD` kernel does.
#[cfg(not(any(target_feature = "avx2", target_arch = "arm")))]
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

/// See the other `dot4`: with AVX2, and on Arm targets without `dsp`'s
/// kernel.
#[cfg(all(any(target_feature = "avx2", target_arch = "arm"), not(tfdqn_arm_dsp)))]
#[inline(always)]
fn dot4(rows: [&[u8]; ROWS], x: &[i16]) -> [i32; ROWS] {
    let mac = |w: u8, x: i16| i32::from(i8::from_le_bytes([w])) * i32::from(x);
    let [r0, r1, r2, r3] = rows;
    let (mut s0, mut s1, mut s2, mut s3) = (0i32, 0i32, 0i32, 0i32);
    for ((((&x, &w0), &w1), &w2), &w3) in x.iter().zip(r0).zip(r1).zip(r2).zip(r3) {
        s0 += mac(w0, x);
        s1 += mac(w1, x);
        s2 += mac(w2, x);
        s3 += mac(w3, x);
    }
    [s0, s1, s2, s3]
}

/// How [`dots`] runs the kernel: `dot4` on the view of the input it is
/// given. On the Cortex-M4F it is `dsp::Kernel` instead, which packs the
/// view first. (`dsp`'s gate is spelt out on each item that depends on it.)
#[cfg(not(tfdqn_arm_dsp))]
struct Kernel;

#[cfg(not(tfdqn_arm_dsp))]
impl Kernel {
    fn new() -> Self {
        Kernel
    }

    fn forget(&mut self) {}

    #[inline(always)]
    fn dot4(&mut self, rows: [&[u8]; ROWS], x: &[i16]) -> [i32; ROWS] {
        dot4(rows, x)
    }
}

#[cfg(tfdqn_arm_dsp)]
use dsp::Kernel;

/// The kernel on Armv7E-M (the Cortex-M4F): `SMLAD`, two 16-bit MACs in
/// one instruction, the way CMSIS-NN's `read_and_pad_reordered` feeds it.
///
/// `SXTB16` splits a word of four int8 weights `w0..w3` into the
/// sign-extended halves `(w0, w2)` and, rotated by a byte, `(w1, w3)`. The
/// input is packed to match, `x0 | x2 << 16` and `x1 | x3 << 16` (CMSIS-NN
/// reorders its input the same way), once for each view of it that
/// [`dots`] reads; each `SMLAD` then adds two products to a row's sum. The
/// products and sums are those of the other kernels, so the results are bit
/// for bit the same (`runtime/mcu/check.sh`: the 64 golden vectors).
///
/// What it costs on the target is measured by `runtime/mcu/check.sh`
/// (opt-level `s`, QEMU's instruction count) and kept in
/// `docs/results/mcu/cortex-m4f.json` (`infer_instructions`,
/// `infer_instructions_per_mac`, `step_instructions`): fewer instructions
/// per MAC than the four scalar sums, whose count the same script gave when
/// this kernel replaced them, for an image a few bytes larger. Most of a
/// forward pass is this loop; requantisation and quantising the input take
/// the rest. Tried and slower in the same measurement: four rows a pass
/// with the input paired inside the loop (four accumulators, five streams
/// and two operands need more than the 13 registers, and LLVM spills the
/// row pointers), and sixteen inputs a step (spilling the operands).
///
/// The gate, `tfdqn_arm_dsp`, is set by `runtime/build.rs` for the
/// Armv7E-M targets (`thumbv7em-*`: Cortex-M4 and M7, which all have the
/// DSP extension): stable Rust does not expose `target_feature = "dsp"`
/// (Arm target features are unstable), and `thumbv8m.main-none-eabihf`,
/// whose other `cfg`s are the same, has no DSP extension in rustc's target
/// and an assembler that refuses these instructions.
#[cfg(tfdqn_arm_dsp)]
pub(crate) mod dsp {
    use super::{LANES, MAX_WIDTH, ROWS};

    // A kernel step is whole iterations of `dot2` (eight inputs).
    const _: () = assert!(LANES.is_multiple_of(8));

    /// A view of a layer's input packed as `SMLAD` operands: for each four
    /// inputs `x0..x3`, the words `x0 | x2 << 16` and `x1 | x3 << 16`.
    ///
    /// One serves a whole forward pass, so that its buffer is cleared once
    /// rather than once a layer; [`Kernel::forget`] starts each layer, since
    /// the layer before rewrote the input in place and the same view then
    /// holds other numbers.
    pub(super) struct Kernel {
        /// Where the view `pairs` was packed from starts, and its length
        /// (`(0, 0)`: none yet). An address, not a borrow: the buffer it
        /// points into is rewritten between layers.
        view: (usize, usize),
        pairs: [[u32; 2]; MAX_WIDTH / 4],
    }

    impl Kernel {
        pub(super) fn new() -> Self {
            Kernel {
                view: (0, 0),
                pairs: [[0; 2]; MAX_WIDTH / 4],
            }
        }

        /// A new layer: nothing packed is current.
        pub(super) fn forget(&mut self) {
            self.view = (0, 0);
        }

        /// The sums of the other targets' `dot4`. `x` is packed unless it is
        /// the view packed last: `dots` reads one view, then the other, and
        /// never goes back.
        #[inline(always)]
        pub(super) fn dot4(&mut self, rows: [&[u8]; ROWS], x: &[i16]) -> [i32; ROWS] {
            if self.view != (x.as_ptr() as usize, x.len()) {
                self.pack(x);
            }
            let pairs = self.pairs.get(..x.len() / 4).unwrap_or(&[]);
            let [r0, r1, r2, r3] = rows;
            let (s0, s1) = dot2(r0, r1, pairs);
            let (s2, s3) = dot2(r2, r3, pairs);
            [s0, s1, s2, s3]
        }

        fn pack(&mut self, x: &[i16]) {
            let half = |v: i16| u32::from(v.cast_unsigned());
            for (pair, &[x0, x1, x2, x3]) in self.pairs.iter_mut().zip(x.as_chunks::<4>().0) {
                *pair = [half(x0) | half(x2) << 16, half(x1) | half(x3) << 16];
            }
            self.view = (x.as_ptr() as usize, x.len());
        }
    }

    /// Two rows' sums over the packed input, eight inputs a step. Two
    /// accumulators leave room in the 13 registers for the three pointers,
    /// the count and four operands, so nothing spills; out of line, one
    /// copy serves both views.
    #[inline(never)]
    pub(crate) fn dot2(r0: &[u8], r1: &[u8], pairs: &[[u32; 2]]) -> (i32, i32) {
        let (r0, r1) = (r0.as_chunks::<8>().0, r1.as_chunks::<8>().0);
        let word = |w: &[u8; 8], k: usize| u32::from_le_bytes([w[k], w[k + 1], w[k + 2], w[k + 3]]);
        let (mut s0, mut s1) = (0i32, 0i32);
        for ((x, w0), w1) in pairs.as_chunks::<2>().0.iter().zip(r0).zip(r1) {
            let [[x02, x13], [y02, y13]] = *x;
            s0 = mac4(s0, word(w0, 0), x02, x13);
            s1 = mac4(s1, word(w1, 0), x02, x13);
            s0 = mac4(s0, word(w0, 4), y02, y13);
            s1 = mac4(s1, word(w1, 4), y02, y13);
        }
        (s0, s1)
    }

    /// `acc + w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3` for the int8 weights
    /// `w0..w3` of `w` (little-endian) and the packed inputs `x02`, `x13`.
    /// No sum here comes near the i32 range (see [`dots`](super::dots)).
    #[inline(always)]
    #[allow(unsafe_code, reason = "SXTB16 and SMLAD have no stable intrinsics")]
    fn mac4(acc: i32, w: u32, x02: u32, x13: u32) -> i32 {
        let sum;
        // SAFETY: register-only instructions: no memory, no stack. SMLAD
        // sets the sticky Q flag on overflow, which cannot happen here and
        // which nothing reads; the flags are left declared clobbered.
        unsafe {
            core::arch::asm!(
                "sxtb16 {t}, {w}",
                "smlad {acc}, {t}, {x02}, {acc}",
                "sxtb16 {w}, {w}, ror #8",
                "smlad {acc}, {w}, {x13}, {acc}",
                acc = inout(reg) acc => sum,
                w = inout(reg) w => _,
                t = out(reg) _,
                x02 = in(reg) x02,
                x13 = in(reg) x13,
                options(pure, nomem, nostack),
            );
        }
        sum
    }
}

/// `sum_i w[i] * x[i]`, plainly: the path of layers with fewer than four
/// channels, kept out of line so it does not weigh on the kernel's code.
#[cold]
#[inline(never)]
fn dot1(w: &[u8], x: &[i16]) -> i32 {
    w.iter().zip(x).fold(0i32, |s, (&w, &x)| {
        s + i32::from(i8::from_le_bytes([w])) * i32::from(x)
    })
}

/// Rows `first..first + ROWS` as `row` reads them, if it reads them all.
#[inline(always)]
fn four_rows<'a>(
    row: impl Fn(usize) -> Option<&'a [u8]>,
    first: usize,
) -> Option<[&'a [u8]; ROWS]> {
    Some([
        row(first)?,
        row(first + 1)?,
        row(first + 2)?,
        row(first + 3)?,
    ])
}

/// The dot products of every output channel of `layer` with `x`, into
/// `acc[..out_len]`, four channels per pass.
///
/// `x` is zero from `in_len` up to the padded width `span`, so a row may be
/// read `span` bytes from its start: the bytes past its end are the next
/// row's first weights and multiply zeros. Near the end of the array, where
/// that would run past the weights, a group reads each row as the `span`
/// bytes that end where the row ends, against `x` read shifted right by
/// the padding (so the previous row's last weights meet the zeros in front). The
/// last group overlaps the one before when the channels do not divide by
/// four; recomputing a channel writes the same sum. Only layers too small
/// for either reading (fewer than four channels) take the one-row path.
///
/// Sums cannot overflow: at most `MAX_WIDTH` products of at most
/// `128 * 255` each, and int32 addition without overflow is associative, so
/// the lane order gives the reference's sums bit for bit.
fn dots(layer: &DenseLayer<'_>, x: &Input, acc: &mut [i32; MAX_WIDTH], kernel: &mut Kernel) {
    let (in_len, out_len) = (layer.in_len.min(MAX_WIDTH), layer.out_len.min(MAX_WIDTH));
    let span = padded(in_len).min(MAX_WIDTH);
    // `pad < LANES = LEAD`, so both views stay inside the buffer.
    let pad = span - in_len;
    let w = layer.weights;
    let x_start = &x[LEAD..LEAD + span];
    let x_end = &x[LEAD - pad..LEAD - pad + span];
    let from_start = |c: usize| w.get(c * in_len..c * in_len + span);
    let to_end = |c: usize| {
        let end = (c + 1) * in_len;
        w.get(end.checked_sub(span)?..end)
    };
    kernel.forget();
    let mut c = 0;
    while c < out_len {
        let first = c.min(out_len.saturating_sub(ROWS));
        let group = if first + ROWS > out_len {
            None
        } else if let Some(rows) = four_rows(from_start, first) {
            Some(kernel.dot4(rows, x_start))
        } else {
            four_rows(to_end, first).map(|rows| kernel.dot4(rows, x_end))
        };
        match (group, acc.get_mut(first..first + ROWS)) {
            (Some(sums), Some(dst)) => {
                dst.copy_from_slice(&sums);
                c = first + ROWS;
            }
            _ => {
                let row = w.get(c * in_len..(c + 1) * in_len).unwrap_or(&[]);
                if let Some(dst) = acc.get_mut(c) {
                    *dst = dot1(row, &x[LEAD..LEAD + in_len]);
                }
                c += 1;
            }
        }
    }
}

/// Quantises the observation feature by feature and centres it on the
/// per-feature zero points, ready for the first layer. Written over plain
/// slices (and `quantize_f32` without branches) so that LLVM vectorises it.
fn quantize_input(blob: &Blob<'_>, obs: &Observation, centered: &mut Input) {
    let input = blob.input_arrays();
    // Arrays (`as_chunks`), not `chunks_exact`: see `dense_requant`.
    let params = input
        .scales
        .as_chunks::<4>()
        .0
        .iter()
        .zip(input.zero_points);
    for ((dst, &x), (&scale, &zp)) in centered[LEAD..].iter_mut().zip(&obs.0).zip(params) {
        let scale = f32::from_le_bytes(scale);
        let zp = i8::from_le_bytes([zp]);
        *dst = i16::from(quantize_f32(x, scale, zp)) - i16::from(zp);
    }
}

/// `bias + dot`, saturating as the reference does. With the headroom a
/// plain add is the same, and the check is loop-invariant (LLVM unswitches
/// it on x86-64). On the Cortex-M4F the saturating add is one `QADD`, and
/// the flag would hold a register in the requantisation loop, which has
/// none to spare.
#[inline(always)]
fn add_bias(headroom: bool, bias: i32, sum: i32) -> i32 {
    if headroom && !cfg!(tfdqn_arm_dsp) {
        bias.wrapping_add(sum)
    } else {
        bias.saturating_add(sum)
    }
}

/// A hidden layer: requantised, saturated, optionally clamped (ReLU) int8
/// out, written back into `x` already centred on the output zero point (the
/// next layer's input), zero up to the padded width.
fn dense_requant(
    layer: &DenseLayer<'_>,
    x: &mut Input,
    acc: &mut [i32; MAX_WIDTH],
    kernel: &mut Kernel,
) {
    dots(layer, x, acc, kernel);
    let zp_out = i32::from(layer.output.zero_point);
    let lo = if layer.relu {
        zp_out
    } else {
        i32::from(i8::MIN)
    };
    // `clamp(scaled + zp, lo, 127) - zp` is `clamp(scaled, lo - zp, 127 - zp)`,
    // saturation included: the centred value the next layer reads, directly.
    let (lo, hi) = (lo - zp_out, i32::from(i8::MAX) - zp_out);
    // Two loops, not a test per channel: a layer of right shifts (every
    // layer the builder writes) needs no test of each shift.
    // A ReLU layer whose zero point is -128 (the builder's) clamps to
    // `[0, 255]`: one `USAT` on the Cortex-M4F, where bounds read from the
    // layer take six instructions.
    let clamp = move |v: i32| v.max(lo).min(hi);
    match (layer.right_shifts, layer.small_sums) {
        (true, true) if [lo, hi] == [0, 255] => {
            requant_into::<2>(layer, acc, x, |v| v.clamp(0, 255))
        }
        (true, true) => requant_into::<2>(layer, acc, x, clamp),
        (true, false) => requant_into::<1>(layer, acc, x, clamp),
        _ => requant_into::<0>(layer, acc, x, clamp),
    }
    let n_out = layer.out_len.min(MAX_WIDTH);
    if let Some(pad) = x.get_mut(LEAD + n_out..LEAD + padded(n_out).min(MAX_WIDTH)) {
        pad.fill(0);
    }
}

/// `layer`'s sums `acc`, biased, requantised and clamped (`clamp`), into
/// `x` (centred on the output zero point). `HOW` is what the layer allows,
/// decided at load: 2, right shifts and sums below `2^30`
/// ([`requantize_right_small`]); 1, right shifts ([`requantize_right`]);
/// 0, any ([`requantize`]). All three give the same values.
#[inline(always)]
fn requant_into<const HOW: u8>(
    layer: &DenseLayer<'_>,
    acc: &[i32; MAX_WIDTH],
    x: &mut Input,
    clamp: impl Fn(i32) -> i32,
) {
    // Read as arrays (`as_chunks`), not `chunks_exact`: at opt-level `s`
    // LLVM stopped inlining `ChunksExact`'s iterator here once the link
    // grew (a call per channel, more instructions per forward pass on the
    // Cortex-M4F by runtime/mcu/check.sh's count).
    let params = layer
        .bias
        .as_chunks::<4>()
        .0
        .iter()
        .zip(layer.multipliers.as_chunks::<4>().0)
        .zip(layer.shifts.iter());
    for ((dst, &sum), ((bias, mult), &shift)) in x[LEAD..].iter_mut().zip(acc.iter()).zip(params) {
        let (bias, mult) = (i32::from_le_bytes(*bias), i32::from_le_bytes(*mult));
        let acc = add_bias(layer.bias_headroom, bias, sum);
        let shift = i8::from_le_bytes([shift]);
        let scaled = match HOW {
            2 => requantize_right_small(acc, mult, shift),
            1 => requantize_right(acc, mult, shift),
            _ => requantize(acc, mult, shift),
        };
        // In [-255, 255]: fits i16.
        *dst = clamp(scaled) as i16;
    }
}

/// The last layer: raw int32 accumulators.
fn dense_acc(
    layer: &DenseLayer<'_>,
    x: &Input,
    acc: &mut [i32; MAX_WIDTH],
    output: &mut [i32],
    kernel: &mut Kernel,
) {
    dots(layer, x, acc, kernel);
    for ((dst, &sum), bias) in output
        .iter_mut()
        .zip(acc.iter())
        .zip(layer.bias.as_chunks::<4>().0)
    {
        let bias = i32::from_le_bytes(*bias);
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
        let mut centered: Input = [0; LEAD + MAX_WIDTH];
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
        let mut kernel = Kernel::new();
        for layer in hidden {
            dense_requant(layer, &mut centered, &mut acc, &mut kernel);
        }
        dense_acc(last, &centered, &mut acc, &mut q.acc, &mut kernel);
        q.scale = last.output.scale;
        q
    }

    /// The greedy action for `obs`: argmax of the Q-values over the blob's
    /// action set, ties to the lowest index (`None` only for a blob with no
    /// outputs, which `Blob::load` refuses).
    pub fn decide(&self, obs: &Observation) -> Option<Action> {
        let set = self.action_set();
        self.q_values(obs)
            .best_action_in(crate::action::ActionMask::of_set(set))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Biases at the ends of the i32 range take the saturating path and
    /// still match the reference; ordinary ones take the plain add.
    #[cfg(feature = "std")]
    #[test]
    fn extreme_biases_saturate_like_the_reference() {
        use crate::host::{default_blob, reference, sample_observations, BlobMetadata};
        let (_, mut qnet, bytes) = default_blob(crate::ActionSet::Paper, 5);
        let blob = Blob::load(&bytes).unwrap();
        assert!(blob.layers().iter().all(|l| l.bias_headroom));
        qnet.layers[0].bias[0] = i32::MAX - 5;
        qnet.layers[0].bias[7] = i32::MIN;
        qnet.layers[1].bias[3] = i32::MIN + 2;
        qnet.layers[2].bias[1] = i32::MAX;
        let bytes = qnet.to_blob(&BlobMetadata::new(
            "t",
            0,
            "t",
            crate::format::Envelope::PAPER,
        ));
        let blob = Blob::load(&bytes).unwrap();
        assert!(blob.layers().iter().all(|l| !l.bias_headroom));
        for obs in sample_observations(3, 300) {
            assert_eq!(
                blob.q_values(&obs).raw(),
                &reference::q_values(&qnet, &obs.0)[..]
            );
        }
    }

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
