//! The detector's host side: the float network the trainer fills, its
//! int8 quantisation, the `.tfdet` writer, and the reference integer
//! forward pass the runtime's [`crate::detector`] is held to bit for bit.
//!
//! Tensors are channels-last (row, column, channel) throughout, and a
//! layer's weights are `[out_ch][row][column][in_ch]`, as in the blob.

use super::{choose_quant, quantize_multiplier, reference};
use crate::detector::format::{
    ConvLayer, DetectorBody, DetectorHeader, DetectorMetadata, DETECTOR_FORMAT_VERSION,
    DETECTOR_MAGIC, INPUT_SCALE, INPUT_ZERO_POINT,
};
use crate::detector::{scratch_needed, Conv};
use crate::format::{Activation, LayerKind, QuantParams, CRC32};

/// One float convolution ("same" padding, channels-last).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatConv {
    /// Input channels.
    pub in_ch: usize,
    /// Output channels.
    pub out_ch: usize,
    /// Window side (1 or 3).
    pub kernel: usize,
    /// Stride (1 or 2).
    pub stride: usize,
    /// Whether a ReLU follows.
    pub relu: bool,
    /// `out_ch * kernel * kernel * in_ch` weights.
    pub weights: Vec<f32>,
    /// `out_ch` biases.
    pub bias: Vec<f32>,
}

impl FloatConv {
    /// The output side for an input of `side`.
    pub fn out_side(&self, side: usize) -> usize {
        side.div_ceil(self.stride)
    }

    /// The layer on `x` (`side x side x in_ch`).
    pub fn forward(&self, x: &[f32], side: usize) -> Vec<f32> {
        let (k, s, pad) = (self.kernel, self.stride, self.kernel / 2);
        let out_side = self.out_side(side);
        let plen = k * k * self.in_ch;
        let mut out = vec![0f32; out_side * out_side * self.out_ch];
        let mut patch = vec![0f32; plen];
        for oy in 0..out_side {
            for ox in 0..out_side {
                window(x, side, self.in_ch, k, oy * s, ox * s, pad, &mut patch);
                for oc in 0..self.out_ch {
                    let w = &self.weights[oc * plen..(oc + 1) * plen];
                    let mut v =
                        self.bias[oc] + w.iter().zip(&patch).map(|(a, b)| a * b).sum::<f32>();
                    if self.relu {
                        v = v.max(0.0);
                    }
                    out[(oy * out_side + ox) * self.out_ch + oc] = v;
                }
            }
        }
        out
    }
}

/// The window of output pixel `(y0, x0)` (input coordinates of its
/// top-left tap before padding) into `patch`, zeros outside.
#[allow(clippy::too_many_arguments, reason = "one window's geometry")]
fn window<T: Copy + Default>(
    x: &[T],
    side: usize,
    ch: usize,
    k: usize,
    y0: usize,
    x0: usize,
    pad: usize,
    patch: &mut [T],
) {
    let mut at = 0;
    for ky in 0..k {
        for kx in 0..k {
            let (iy, ix) = ((y0 + ky).checked_sub(pad), (x0 + kx).checked_sub(pad));
            match (iy, ix) {
                (Some(iy), Some(ix)) if iy < side && ix < side => {
                    let src = (iy * side + ix) * ch;
                    patch[at..at + ch].copy_from_slice(&x[src..src + ch]);
                }
                _ => patch[at..at + ch].fill(T::default()),
            }
            at += ch;
        }
    }
}

/// A float detector: its layers and the rules of its input.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatDetector {
    /// Input first; the last has one channel and no ReLU.
    pub layers: Vec<FloatConv>,
    /// Ground metres a pixel ([`crate::detector::input_side`]).
    pub gsd_m: f32,
    /// Largest input side.
    pub max_side: usize,
}

/// The shipped detector's layers, `(in_ch, out_ch, kernel, stride, relu)`:
/// FOMO's shape at a small width. Three stride-2 layers make 8-pixel cells;
/// the channels widen where the picture is small, so that most of the
/// work is at a quarter and an eighth of the input's side; a cell's
/// receptive field is 39 pixels, four car lengths at 0.5 m a pixel. The
/// last layer is the 1 x 1 head.
pub const FOMO_LAYERS: [(usize, usize, usize, usize, bool); 6] = [
    (1, 8, 3, 2, true),
    (8, 16, 3, 2, true),
    (16, 32, 3, 1, true),
    (32, 32, 3, 2, true),
    (32, 32, 3, 1, true),
    (32, 1, 1, 1, false),
];

impl FloatDetector {
    /// A detector of `shape` (as [`FOMO_LAYERS`]) with He-initialised
    /// weights drawn from `seed` and zero biases.
    pub fn random(
        shape: &[(usize, usize, usize, usize, bool)],
        gsd_m: f32,
        max_side: usize,
        seed: u64,
    ) -> FloatDetector {
        let mut rng = super::SplitMix64::new(seed);
        let layers = shape
            .iter()
            .map(|&(in_ch, out_ch, kernel, stride, relu)| {
                let fan_in = (kernel * kernel * in_ch) as f64;
                let bound = (6.0 / fan_in).sqrt();
                let weights = (0..out_ch * kernel * kernel * in_ch)
                    .map(|_| ((rng.next_f64() * 2.0 - 1.0) * bound) as f32)
                    .collect();
                FloatConv {
                    in_ch,
                    out_ch,
                    kernel,
                    stride,
                    relu,
                    weights,
                    bias: vec![0.0; out_ch],
                }
            })
            .collect();
        FloatDetector {
            layers,
            gsd_m,
            max_side,
        }
    }

    /// Every layer's output for the input `x` (`side x side`, real values).
    pub fn activations(&self, x: &[f32], side: usize) -> Vec<(Vec<f32>, usize)> {
        let mut out: Vec<(Vec<f32>, usize)> = Vec::with_capacity(self.layers.len());
        let (mut cur, mut s) = (x.to_vec(), side);
        for l in &self.layers {
            let y = l.forward(&cur, s);
            s = l.out_side(s);
            out.push((y.clone(), s));
            cur = y;
        }
        out
    }

    /// The real input of a resampled int8 frame: `(q + 128) / 255`.
    pub fn real_input(q: &[i8]) -> Vec<f32> {
        q.iter()
            .map(|&v| (f32::from(v) - f32::from(INPUT_ZERO_POINT)) * INPUT_SCALE)
            .collect()
    }
}

/// One int8 convolution as the blob stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantConv {
    /// Input channels.
    pub in_ch: usize,
    /// Output channels.
    pub out_ch: usize,
    /// Window side.
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
    /// ReLU after.
    pub relu: bool,
    /// int8 weights, as [`FloatConv::weights`].
    pub weights: Vec<i8>,
    /// Per-channel weight scales.
    pub weight_scales: Vec<f32>,
    /// int32 biases at `s_in * s_w`.
    pub bias: Vec<i32>,
    /// Q31 multipliers.
    pub multipliers: Vec<i32>,
    /// Shifts.
    pub shifts: Vec<i8>,
    /// Output quantisation.
    pub output: QuantParams,
}

/// An int8 detector, ready to write.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantDetector {
    /// The layers.
    pub layers: Vec<QuantConv>,
    /// Ground metres a pixel.
    pub gsd_m: f32,
    /// Largest input side.
    pub max_side: usize,
    /// The head level at and above which a cell is a car.
    pub threshold: i8,
}

/// Quantises `net` per channel (weights symmetric, activations asymmetric
/// over the ranges its float layers reach on `calibration`, each a
/// resampled int8 frame with its side), with the detection threshold at
/// the head logit `threshold_logit`.
pub fn quantize_detector(
    net: &FloatDetector,
    calibration: &[(Vec<i8>, usize)],
    threshold_logit: f32,
) -> QuantDetector {
    let n = net.layers.len();
    let mut ranges = vec![(0f32, 0f32); n];
    for (q, side) in calibration {
        let x = FloatDetector::real_input(q);
        for (r, (y, _)) in ranges.iter_mut().zip(net.activations(&x, *side)) {
            for v in y {
                r.0 = r.0.min(v);
                r.1 = r.1.max(v);
            }
        }
    }
    let mut s_in = INPUT_SCALE;
    let mut layers = Vec::with_capacity(n);
    for (l, &(lo, hi)) in net.layers.iter().zip(&ranges) {
        let output = choose_quant(lo, hi);
        let plen = l.kernel * l.kernel * l.in_ch;
        let mut q = QuantConv {
            in_ch: l.in_ch,
            out_ch: l.out_ch,
            kernel: l.kernel,
            stride: l.stride,
            relu: l.relu,
            weights: Vec::with_capacity(l.weights.len()),
            weight_scales: Vec::with_capacity(l.out_ch),
            bias: Vec::with_capacity(l.out_ch),
            multipliers: Vec::with_capacity(l.out_ch),
            shifts: Vec::with_capacity(l.out_ch),
            output,
        };
        for oc in 0..l.out_ch {
            let w = &l.weights[oc * plen..(oc + 1) * plen];
            let max = w.iter().fold(0f32, |m, v| m.max(v.abs()));
            let s_w = if max > 1e-12 { max / 127.0 } else { 1e-12 };
            q.weights.extend(
                w.iter()
                    .map(|v| (v / s_w).round().clamp(-127.0, 127.0) as i8),
            );
            q.weight_scales.push(s_w);
            let s_acc = f64::from(s_in) * f64::from(s_w);
            let b = (f64::from(l.bias[oc]) / s_acc).round();
            q.bias
                .push(b.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32);
            let (m, s) = quantize_multiplier(s_acc / f64::from(output.scale));
            q.multipliers.push(m);
            q.shifts.push(s);
        }
        s_in = output.scale;
        layers.push(q);
    }
    let head = layers.last().map_or(
        QuantParams {
            scale: 1.0,
            zero_point: 0,
        },
        |l| l.output,
    );
    QuantDetector {
        layers,
        gsd_m: net.gsd_m,
        max_side: net.max_side,
        threshold: reference::quantize(threshold_logit, head.scale, head.zero_point),
    }
}

fn le<T: Copy, const N: usize>(xs: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    xs.iter().flat_map(|&x| f(x)).collect()
}

impl QuantDetector {
    /// The blob's bytes, with its CRC.
    pub fn to_blob(&self, metadata: DetectorMetadata<'_>) -> Vec<u8> {
        self.to_blob_with(metadata, |_| {})
    }

    /// The blob's bytes after `mutate` changed its body, with a fresh CRC:
    /// how tests craft blobs the quantiser never would (a valid CRC over
    /// nonsense).
    pub fn to_blob_with(
        &self,
        metadata: DetectorMetadata<'_>,
        mutate: impl FnOnce(&mut DetectorBody<'_, Vec<ConvLayer<'_>>>),
    ) -> Vec<u8> {
        let arrays: Vec<[Vec<u8>; 5]> = self
            .layers
            .iter()
            .map(|l| {
                [
                    le(&l.weights, i8::to_le_bytes),
                    le(&l.weight_scales, f32::to_le_bytes),
                    le(&l.bias, i32::to_le_bytes),
                    le(&l.multipliers, i32::to_le_bytes),
                    le(&l.shifts, i8::to_le_bytes),
                ]
            })
            .collect();
        let layers: Vec<ConvLayer<'_>> = self
            .layers
            .iter()
            .zip(&arrays)
            .map(|(l, [w, ws, b, m, s])| ConvLayer {
                kind: LayerKind::Conv2d as u8,
                activation: if l.relu {
                    Activation::Relu as u8
                } else {
                    Activation::Identity as u8
                },
                in_ch: l.in_ch as u16,
                out_ch: l.out_ch as u16,
                kernel: l.kernel as u8,
                stride: l.stride as u8,
                weights: w,
                weight_scales: ws,
                bias: b,
                multipliers: m,
                shifts: s,
                output: l.output,
            })
            .collect();
        let mut body = DetectorBody {
            header: DetectorHeader {
                magic: DETECTOR_MAGIC,
                version: DETECTOR_FORMAT_VERSION,
            },
            max_side: self.max_side as u16,
            gsd_m: self.gsd_m,
            threshold: self.threshold,
            scratch_len: self.scratch_len() as u32,
            layers,
            metadata,
        };
        mutate(&mut body);
        write_detector_blob(&DetectorBody {
            header: body.header,
            max_side: body.max_side,
            gsd_m: body.gsd_m,
            threshold: body.threshold,
            scratch_len: body.scratch_len,
            layers: body.layers.as_slice(),
            metadata: body.metadata,
        })
    }

    /// The scratch its runtime twin needs.
    pub fn scratch_len(&self) -> usize {
        let convs: Vec<Conv<'_>> = self
            .layers
            .iter()
            .map(|l| Conv {
                in_ch: l.in_ch,
                out_ch: l.out_ch,
                kernel: l.kernel,
                stride: l.stride,
                relu: l.relu,
                zp_in: 0,
                zp_out: 0,
                weights: &[],
                bias: &[],
                multipliers: &[],
                shifts: &[],
            })
            .collect();
        scratch_needed(&convs, self.max_side)
    }

    /// The reference integer forward pass: the head's int8 logits for a
    /// resampled frame `q` (`side x side`), with the heat map's side.
    /// Written plainly from TFLM's reference convolution, apart from the
    /// runtime's.
    pub fn reference_heat(&self, q: &[i8], side: usize) -> (Vec<i8>, usize) {
        let (mut x, mut s, mut zp_in) = (q.to_vec(), side, i32::from(INPUT_ZERO_POINT));
        for l in &self.layers {
            let (k, pad) = (l.kernel, l.kernel / 2);
            let out_side = s.div_ceil(l.stride);
            let mut y = vec![0i8; out_side * out_side * l.out_ch];
            let zp_out = i32::from(l.output.zero_point);
            for oy in 0..out_side {
                for ox in 0..out_side {
                    for oc in 0..l.out_ch {
                        let mut acc: i64 = 0;
                        for ky in 0..k {
                            for kx in 0..k {
                                let iy = (oy * l.stride + ky) as i64 - pad as i64;
                                let ix = (ox * l.stride + kx) as i64 - pad as i64;
                                if iy < 0 || ix < 0 || iy >= s as i64 || ix >= s as i64 {
                                    continue;
                                }
                                for ic in 0..l.in_ch {
                                    let xv = i64::from(
                                        x[((iy as usize) * s + ix as usize) * l.in_ch + ic],
                                    );
                                    let w = l.weights[((oc * k + ky) * k + kx) * l.in_ch + ic];
                                    acc += i64::from(w) * (xv - i64::from(zp_in));
                                }
                            }
                        }
                        let acc = (acc + i64::from(l.bias[oc]))
                            .clamp(i64::from(i32::MIN), i64::from(i32::MAX))
                            as i32;
                        let mut v = reference::mbqm(acc, l.multipliers[oc], l.shifts[oc])
                            .saturating_add(zp_out);
                        if l.relu {
                            v = v.max(zp_out);
                        }
                        y[(oy * out_side + ox) * l.out_ch + oc] = v.clamp(-128, 127) as i8;
                    }
                }
            }
            x = y;
            s = out_side;
            zp_in = zp_out;
        }
        (x, s)
    }
}

/// Serialises any detector body (valid or not) with its CRC: the one
/// detector writer, which tests use to make blobs the quantiser never would.
pub fn write_detector_blob(body: &DetectorBody<'_, &[ConvLayer<'_>]>) -> Vec<u8> {
    // Serialising into a Vec cannot fail for these types.
    postcard::to_stdvec_crc32(body, CRC32.digest()).unwrap_or_default()
}
