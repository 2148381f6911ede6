//! The int8 convolution: one layer of the detector, channels-last.
//!
//! Each output pixel gathers its window, centred on the input's zero point
//! (so padding is zeros: the format pads with real 0), into a stack buffer
//! of `i16`, then takes each output channel's dot product with it, as
//! CMSIS-NN's `arm_convolve_s8` gathers a window (its im2col) for its
//! matrix kernel. The accumulator is requantised per channel exactly as a
//! dense layer's ([`crate::quant::requantize`]), so the host's reference
//! (`runtime::host::detector`) gives the same bytes.

use crate::limits::{MAX_CONV_CHANNELS, MAX_CONV_PATCH};
use crate::quant::requantize;

/// Each output channel's dot product of its weight row (`plen` int8 values,
/// rows one after another in `weights`) with the window `x`, into `acc`.
/// At most 576 products of 128 * 255 each: no sum overflows.
#[cfg(not(tfdqn_arm_dsp))]
fn dots(weights: &[u8], plen: usize, x: &[i16], acc: &mut [i32]) {
    for (a, w) in acc.iter_mut().zip(weights.chunks_exact(plen.max(1))) {
        *a = w.iter().zip(x).fold(0i32, |s, (&w, &x)| {
            s + i32::from(i8::from_le_bytes([w])) * i32::from(x)
        });
    }
}

/// The same sums on the Cortex-M4F: the window packed once as `SMLAD`
/// operands, then two rows at a time through the dense layers' kernel
/// (`network::dsp::dot2`), which needs whole steps of eight values; a
/// window of another length (the first layer's nine) takes the plain sums.
#[cfg(tfdqn_arm_dsp)]
fn dots(weights: &[u8], plen: usize, x: &[i16], acc: &mut [i32]) {
    let plain = |w: &[u8]| {
        w.iter().zip(x).fold(0i32, |s, (&w, &x)| {
            s + i32::from(i8::from_le_bytes([w])) * i32::from(x)
        })
    };
    let rows = weights.chunks_exact(plen.max(1));
    if !plen.is_multiple_of(8) {
        for (a, w) in acc.iter_mut().zip(rows) {
            *a = plain(w);
        }
        return;
    }
    let mut pairs = [[0u32; 2]; MAX_CONV_PATCH / 4];
    let half = |v: i16| u32::from(v.cast_unsigned());
    for (pair, &[x0, x1, x2, x3]) in pairs.iter_mut().zip(x.as_chunks::<4>().0) {
        *pair = [half(x0) | half(x2) << 16, half(x1) | half(x3) << 16];
    }
    let pairs = &pairs[..(plen / 4).min(MAX_CONV_PATCH / 4)];
    let mut rows = rows;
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
        let pad = self.kernel / 2;
        let zp_in = i16::from(self.zp_in);
        let zp_out = i32::from(self.zp_out);
        let lo = if self.relu {
            zp_out
        } else {
            i32::from(i8::MIN)
        };
        let mut patch = [0i16; MAX_CONV_PATCH];
        let mut out = dst.chunks_exact_mut(self.out_ch.max(1));
        for oy in 0..out_side {
            for ox in 0..out_side {
                // The window, centred; taps outside the frame stay zero.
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
                let Some(pixel) = out.next() else {
                    return out_side;
                };
                let mut acc = [0i32; MAX_CONV_CHANNELS];
                let acc = &mut acc[..self.out_ch.min(MAX_CONV_CHANNELS)];
                dots(self.weights, plen, &patch[..plen], acc);
                let params = self
                    .bias
                    .as_chunks::<4>()
                    .0
                    .iter()
                    .zip(self.multipliers.as_chunks::<4>().0)
                    .zip(self.shifts);
                for ((d, &dot), ((bias, mult), &shift)) in
                    pixel.iter_mut().zip(acc.iter()).zip(params)
                {
                    let acc = i32::from_le_bytes(*bias).saturating_add(dot);
                    let q = requantize(acc, i32::from_le_bytes(*mult), i8::from_le_bytes([shift]));
                    *d = q.saturating_add(zp_out).clamp(lo, i32::from(i8::MAX)) as i8;
                }
            }
        }
        out_side
    }
}
