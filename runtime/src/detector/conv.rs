//! The int8 convolution: one layer of the detector, channels-last.
//!
//! Each output pixel gathers its window, centred on the input's zero point
//! (so padding is zeros: the format pads with real 0), into a stack buffer
//! of `i16`, then takes each output channel's dot product with it, as
//! CMSIS-NN's `arm_convolve_s8` gathers a window (its im2col) for its
//! matrix kernel. On the Cortex-M4F a window of whole groups of four
//! channels is gathered straight into the `SMLAD` kernel's packed operands
//! (`SXTAB16`, two instructions for four values). The accumulator is requantised per channel exactly as a
//! dense layer's ([`crate::quant::requantize`]), so the host's reference
//! (`runtime::host::detector`) gives the same bytes.

use crate::limits::{MAX_CONV_CHANNELS, MAX_CONV_PATCH};
use crate::quant::{requantize, requantize_right_small};

/// Each output channel's dot product of its weight row (`plen` int8 values,
/// rows one after another in `weights`) with the window `x`, into `acc`.
/// At most 576 products of 128 * 255 each: no sum overflows. On the
/// Cortex-M4F the windows go through `SMLAD` instead ([`dots_packed`],
/// `dots_with_tail`).
#[cfg(not(tfdqn_arm_dsp))]
fn dots(weights: &[u8], plen: usize, x: &[i16], acc: &mut [i32]) {
    // Rows sliced by index, not `chunks_exact`: at the Cortex-M4F's
    // opt-level `s` LLVM called out of line for each `ChunksExact` row
    // (two calls a row, more than its nine products cost).
    let x = x.get(..plen).unwrap_or(x);
    for (i, a) in acc.iter_mut().enumerate() {
        let Some(w) = weights.get(i * plen..(i + 1) * plen) else {
            return;
        };
        let mut s = 0i32;
        for (&w, &x) in w.iter().zip(x) {
            s += i32::from(i8::from_le_bytes([w])) * i32::from(x);
        }
        *a = s;
    }
}

/// The same sums on the Cortex-M4F, for a window already packed as
/// `SMLAD` operands ([`pack4`], `plen / 4` pairs): two rows at a time
/// through the dense layers' kernel (`network::dsp::dot2`).
#[cfg(tfdqn_arm_dsp)]
fn dots_packed(weights: &[u8], plen: usize, pairs: &[[u32; 2]], acc: &mut [i32]) {
    let mut rows = weights.chunks_exact(plen.max(1));
    let mut acc = acc.iter_mut();
    while let Some(r0) = rows.next() {
        let Some(a0) = acc.next() else { return };
        match (rows.next(), acc.next()) {
            (Some(r1), Some(a1)) => {
                (*a0, *a1) = crate::network::dsp::dot2(r0, r1, pairs);
            }
            _ => *a0 = crate::network::dsp::dot2(r0, r0, pairs).0,
        }
    }
}

/// The sums of [`dots`] on the Cortex-M4F for a window of no whole
/// number of kernel steps (the first layer's nine values): its whole steps
/// packed into `pairs` and through `dot2`, the rest plainly.
#[cfg(tfdqn_arm_dsp)]
fn dots_with_tail(weights: &[u8], plen: usize, x: &[i16], pairs: &mut [[u32; 2]], acc: &mut [i32]) {
    let whole = plen / 8 * 8;
    let half = |v: i16| u32::from(v.cast_unsigned());
    for (pair, &[x0, x1, x2, x3]) in pairs
        .iter_mut()
        .zip(x[..whole.min(x.len())].as_chunks::<4>().0)
    {
        *pair = [half(x0) | half(x2) << 16, half(x1) | half(x3) << 16];
    }
    let pairs = pairs.get(..whole / 4).unwrap_or(&[]);
    let x_tail = x.get(whole..).unwrap_or(&[]);
    let tail = |w: &[u8]| -> i32 {
        let w = w.get(whole..).unwrap_or(&[]);
        w.iter()
            .zip(x_tail)
            .map(|(&w, &x)| i32::from(i8::from_le_bytes([w])) * i32::from(x))
            .sum()
    };
    let row = |i: usize| weights.get(i * plen..(i + 1) * plen).unwrap_or(&[]);
    for (k, two) in acc.chunks_mut(2).enumerate() {
        let (r0, r1) = (row(2 * k), row(2 * k + 1));
        match two {
            [a0, a1] => {
                let (s0, s1) = crate::network::dsp::dot2(r0, r1, pairs);
                (*a0, *a1) = (s0 + tail(r0), s1 + tail(r1));
            }
            [a0] => *a0 = crate::network::dsp::dot2(r0, r0, pairs).0 + tail(r0),
            _ => {}
        }
    }
}

/// Four int8 inputs (the little-endian `word`) centred on the zero point
/// and packed as the kernel's operands, `x0 | x2 << 16` and
/// `x1 | x3 << 16`: two `SXTAB16`s, which add each sign-extended byte
/// pair to `offset`'s halves (`-zp` in each), in place of four
/// subtractions and the shifts and ors of packing.
#[cfg(tfdqn_arm_dsp)]
#[inline(always)]
#[allow(unsafe_code, reason = "SXTAB16 has no stable intrinsic")]
fn pack4(offset: u32, word: u32) -> [u32; 2] {
    let (lo, hi);
    // SAFETY: register-only instructions: no memory, no stack, no flags.
    unsafe {
        core::arch::asm!(
            "sxtab16 {lo}, {off}, {w}",
            "sxtab16 {hi}, {off}, {w}, ror #8",
            lo = out(reg) lo,
            hi = out(reg) hi,
            off = in(reg) offset,
            w = in(reg) word,
            options(pure, nomem, nostack, preserves_flags),
        );
    }
    [lo, hi]
}

/// A validated convolution layer, its arrays borrowed from the blob.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conv<'a> {
    /// Input channels.
    pub in_ch: usize,
    /// Output channels.
    pub out_ch: usize,
    /// Window side, pixels (1 or 3).
    pub kernel: usize,
    /// Stride, pixels (1 or 2).
    pub stride: usize,
    /// Whether the output is clamped at its zero point (ReLU).
    pub relu: bool,
    /// The input's zero point.
    pub zp_in: i8,
    /// The output's zero point.
    pub zp_out: i8,
    /// `out_ch` rows of `kernel * kernel * in_ch` int8 weights.
    pub weights: &'a [u8],
    /// `out_ch` i32 biases, little-endian.
    pub bias: &'a [u8],
    /// `out_ch` Q31 multipliers, little-endian.
    pub multipliers: &'a [u8],
    /// `out_ch` shifts.
    pub shifts: &'a [u8],
}

impl Conv<'_> {
    /// The output side for an input of `side` pixels: `ceil(side / stride)`.
    pub fn out_side(&self, side: usize) -> usize {
        side.div_ceil(self.stride.max(1))
    }

    /// Values in one output pixel's window.
    pub fn patch_len(&self) -> usize {
        self.kernel * self.kernel * self.in_ch
    }

    /// Runs the layer on `src` (`side x side x in_ch`) into `dst`
    /// (`out_side x out_side x out_ch`), returning the output side. A
    /// buffer too short for the shape leaves the rest of the output
    /// unwritten rather than panicking (the detector sizes them from the
    /// validated layers, so it never happens there).
    pub fn run(&self, src: &[i8], side: usize, dst: &mut [i8]) -> usize {
        let out_side = self.out_side(side);
        let plen = self.patch_len().min(MAX_CONV_PATCH);
        let zp_out = i32::from(self.zp_out);
        let lo = if self.relu {
            zp_out
        } else {
            i32::from(i8::MIN)
        };
        let mut patch = [0i16; MAX_CONV_PATCH];
        #[cfg(tfdqn_arm_dsp)]
        let mut pairs = [[0u32; 2]; MAX_CONV_PATCH / 4];
        let mut acc = [0i32; MAX_CONV_CHANNELS];
        let acc = &mut acc[..self.out_ch.min(MAX_CONV_CHANNELS)];
        let fast = self.fast_requant();
        // On the Cortex-M4F, windows of whole groups of four channels and
        // whole kernel steps are packed straight from the int8 input.
        #[cfg(tfdqn_arm_dsp)]
        let packed = self.in_ch.is_multiple_of(4) && plen.is_multiple_of(8);
        #[cfg(tfdqn_arm_dsp)]
        let offset = {
            let minus_zp = u32::from((-i16::from(self.zp_in)).cast_unsigned());
            minus_zp | minus_zp << 16
        };
        let mut out = dst.chunks_exact_mut(self.out_ch.max(1));
        for oy in 0..out_side {
            for ox in 0..out_side {
                #[cfg(tfdqn_arm_dsp)]
                if packed {
                    self.pack_window(src, side, [oy, ox], offset, &mut pairs);
                    let Some(pixel) = out.next() else {
                        return out_side;
                    };
                    dots_packed(self.weights, plen, &pairs[..plen / 4], acc);
                    if fast {
                        self.requantize_into::<true>(pixel, acc, zp_out, lo);
                    } else {
                        self.requantize_into::<false>(pixel, acc, zp_out, lo);
                    }
                    continue;
                }
                self.gather(src, side, [oy, ox], &mut patch);
                let Some(pixel) = out.next() else {
                    return out_side;
                };
                #[cfg(not(tfdqn_arm_dsp))]
                dots(self.weights, plen, &patch[..plen], acc);
                #[cfg(tfdqn_arm_dsp)]
                dots_with_tail(self.weights, plen, &patch[..plen], &mut pairs, acc);
                if fast {
                    self.requantize_into::<true>(pixel, acc, zp_out, lo);
                } else {
                    self.requantize_into::<false>(pixel, acc, zp_out, lo);
                }
            }
        }
        out_side
    }

    /// Where output pixel `[oy, ox]`'s window starts in an input of
    /// `side` (row, column), when the whole window lies inside it: then
    /// each of its rows is one run of `kernel * in_ch` values.
    fn inside(&self, side: usize, [oy, ox]: [usize; 2]) -> Option<[usize; 2]> {
        let pad = self.kernel / 2;
        let y0 = (oy * self.stride).checked_sub(pad)?;
        let x0 = (ox * self.stride).checked_sub(pad)?;
        (y0 + self.kernel <= side && x0 + self.kernel <= side).then_some([y0, x0])
    }

    /// Output pixel `[oy, ox]`'s window, centred on the input's zero
    /// point, into `patch`; taps outside the frame are zero.
    fn gather(&self, src: &[i8], side: usize, [oy, ox]: [usize; 2], patch: &mut [i16]) {
        let zp_in = i16::from(self.zp_in);
        let run = self.kernel * self.in_ch;
        if let Some([y0, x0]) = self.inside(side, [oy, ox]) {
            for ky in 0..self.kernel {
                let from = ((y0 + ky) * side + x0) * self.in_ch;
                let row = src.get(from..from + run).unwrap_or(&[]);
                let dst = patch.get_mut(ky * run..(ky + 1) * run).unwrap_or(&mut []);
                for (d, &v) in dst.iter_mut().zip(row) {
                    *d = i16::from(v) - zp_in;
                }
            }
            return;
        }
        let pad = self.kernel / 2;
        let mut k = 0;
        for ky in 0..self.kernel {
            let iy = (oy * self.stride + ky)
                .checked_sub(pad)
                .filter(|&y| y < side);
            for kx in 0..self.kernel {
                let ix = (ox * self.stride + kx)
                    .checked_sub(pad)
                    .filter(|&x| x < side);
                let dst = patch.get_mut(k..k + self.in_ch).unwrap_or(&mut []);
                match (iy, ix) {
                    (Some(iy), Some(ix)) => {
                        let at = (iy * side + ix) * self.in_ch;
                        let px = src.get(at..at + self.in_ch).unwrap_or(&[]);
                        for (d, &v) in dst.iter_mut().zip(px) {
                            *d = i16::from(v) - zp_in;
                        }
                    }
                    _ => dst.fill(0),
                }
                k += self.in_ch;
            }
        }
    }

    /// Whether [`Conv::requantize_into`] may take its fast path: every
    /// shift a right shift, every bias far enough inside `±2^30` that a
    /// sum stays below it ([`crate::quant::requantize_right_small`]), and
    /// a ReLU at zero point -128, whose clamp is to `[0, 255]` before the
    /// zero point (one `USAT` on the Cortex-M4F). The builder writes such
    /// layers; others take the general path, with the same values.
    fn fast_requant(&self) -> bool {
        // The largest window sum: MAX_CONV_PATCH products of 128 * 255.
        const MAX_SUM: i32 = (MAX_CONV_PATCH * 128 * 255) as i32;
        let small = (-(1 << 30) + 1 + MAX_SUM)..=((1 << 30) - 1 - MAX_SUM);
        self.relu
            && self.zp_out == i8::MIN
            && self
                .shifts
                .iter()
                .all(|&s| (-31..=-1).contains(&i8::from_le_bytes([s])))
            && self
                .bias
                .as_chunks::<4>()
                .0
                .iter()
                .all(|b| small.contains(&i32::from_le_bytes(*b)))
    }

    /// One output pixel from its channels' sums: bias, requantisation,
    /// the output zero point and the clamp (ReLU at `lo`); `FAST` when
    /// [`Conv::fast_requant`] holds.
    #[inline(always)]
    fn requantize_into<const FAST: bool>(
        &self,
        pixel: &mut [i8],
        acc: &[i32],
        zp_out: i32,
        lo: i32,
    ) {
        let params = self
            .bias
            .as_chunks::<4>()
            .0
            .iter()
            .zip(self.multipliers.as_chunks::<4>().0)
            .zip(self.shifts);
        for ((d, &dot), ((bias, mult), &shift)) in pixel.iter_mut().zip(acc.iter()).zip(params) {
            let acc = i32::from_le_bytes(*bias).saturating_add(dot);
            let (mult, shift) = (i32::from_le_bytes(*mult), i8::from_le_bytes([shift]));
            *d = if FAST {
                (requantize_right_small(acc, mult, shift).clamp(0, 255) - 128) as i8
            } else {
                let q = requantize(acc, mult, shift);
                q.saturating_add(zp_out).clamp(lo, i32::from(i8::MAX)) as i8
            };
        }
    }

    /// Output pixel `[oy, ox]`'s window packed as `SMLAD` operands
    /// ([`pack4`]) into `pairs`, for a layer whose channels come in whole
    /// groups of four: one word load a group, taps outside the frame
    /// zero (real 0, as the generic path pads).
    #[cfg(tfdqn_arm_dsp)]
    fn pack_window(
        &self,
        src: &[i8],
        side: usize,
        [oy, ox]: [usize; 2],
        offset: u32,
        pairs: &mut [[u32; 2]],
    ) {
        if let Some([y0, x0]) = self.inside(side, [oy, ox]) {
            let run = self.kernel * self.in_ch;
            for ky in 0..self.kernel {
                let from = ((y0 + ky) * side + x0) * self.in_ch;
                let row = src.get(from..from + run).unwrap_or(&[]);
                let dst = pairs
                    .get_mut(ky * run / 4..(ky + 1) * run / 4)
                    .unwrap_or(&mut []);
                for (d, w) in dst.iter_mut().zip(row.as_chunks::<4>().0) {
                    *d = pack4(offset, u32::from_le_bytes(w.map(i8::cast_unsigned)));
                }
            }
            return;
        }
        let pad = self.kernel / 2;
        let groups = self.in_ch / 4;
        let mut k = 0;
        for ky in 0..self.kernel {
            let iy = (oy * self.stride + ky)
                .checked_sub(pad)
                .filter(|&y| y < side);
            for kx in 0..self.kernel {
                let ix = (ox * self.stride + kx)
                    .checked_sub(pad)
                    .filter(|&x| x < side);
                let dst = pairs.get_mut(k..k + groups).unwrap_or(&mut []);
                match (iy, ix) {
                    (Some(iy), Some(ix)) => {
                        let at = (iy * side + ix) * self.in_ch;
                        let px = src.get(at..at + self.in_ch).unwrap_or(&[]);
                        for (d, w) in dst.iter_mut().zip(px.as_chunks::<4>().0) {
                            let word = u32::from_le_bytes(w.map(i8::cast_unsigned));
                            *d = pack4(offset, word);
                        }
                    }
                    _ => dst.fill([0, 0]),
                }
                k += groups;
            }
        }
    }
}
