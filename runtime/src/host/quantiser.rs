//! The quantiser: a [`FloatNetwork`] to an int8 [`QuantNetwork`] in the TFLM
//! / CMSIS-NN scheme, with activation ranges measured ([`quantize`]) or given
//! ([`quantize_with_ranges`]).

use crate::action::ActionSet;
use crate::format::QuantParams;
use crate::limits::{MAX_LAYERS, MAX_WIDTH};
use crate::observation::{Contract, Observation, OBS_LEN};

use super::rounding::{covariance, inverse_cholesky, round_row};
use super::{BuildError, FloatNetwork};

/// One quantised layer, owned (what the builder writes and the reference runs).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantLayer {
    /// Inputs.
    pub in_len: usize,
    /// Outputs.
    pub out_len: usize,
    /// Whether the output is clamped at its zero point.
    pub relu: bool,
    /// int8 weights, row-major by output channel.
    pub weights: Vec<i8>,
    /// Per-channel weight scales.
    pub weight_scales: Vec<f32>,
    /// Per-channel int32 biases at scale `s_in * s_w[c]`.
    pub bias: Vec<i32>,
    /// Per-channel Q31 multipliers (empty for the last layer).
    pub multipliers: Vec<i32>,
    /// Per-channel shifts (empty for the last layer).
    pub shifts: Vec<i8>,
    /// Output quantisation; for the last layer the Q-value scale and zero point 0.
    pub output: QuantParams,
}

/// A quantised network, owned.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantNetwork {
    /// The actions the last layer scores.
    pub action_set: ActionSet,
    /// Quantisation of each observation feature; the first layer's weights
    /// have these scales folded in (see [`crate::format::InputQuant`]).
    pub input: Vec<QuantParams>,
    /// Layers, input first.
    pub layers: Vec<QuantLayer>,
}

impl QuantNetwork {
    /// The observation contract it reads, by its input width.
    pub fn contract(&self) -> Option<Contract> {
        Contract::of_len(self.input.len())
    }

    /// Multiply-accumulates per decision.
    pub fn macs(&self) -> usize {
        self.layers.iter().map(|l| l.in_len * l.out_len).sum()
    }
}

/// Asymmetric int8 parameters covering `[min, max]` (widened to hold 0,
/// so real zero is exactly representable, as TFLM requires).
pub fn choose_quant(min: f32, max: f32) -> QuantParams {
    let (min, max) = (min.min(0.0), max.max(0.0));
    let range = max - min;
    let scale = if range > 1e-12 { range / 255.0 } else { 1.0 };
    let zp = (-128.0 - min / scale).round().clamp(-128.0, 127.0);
    QuantParams {
        scale,
        zero_point: zp as i8,
    }
}

/// Q31 multiplier and shift for a real multiplier `m` (TFLM `QuantizeMultiplier`).
pub fn quantize_multiplier(m: f64) -> (i32, i8) {
    if !(m.is_finite() && m > 0.0) {
        return (0, 0);
    }
    // frexp: m = q 2^e with q in [0.5, 1).
    let mut e = m.log2().floor() as i32 + 1;
    let mut q = m / 2f64.powi(e);
    while q >= 1.0 {
        q /= 2.0;
        e += 1;
    }
    while q < 0.5 {
        q *= 2.0;
        e -= 1;
    }
    let mut q_fixed = (q * 2f64.powi(31)).round() as i64;
    if q_fixed == 1i64 << 31 {
        q_fixed /= 2;
        e += 1;
    }
    if e < i32::from(crate::quant::MIN_SHIFT) {
        return (0, 0);
    }
    if e > i32::from(crate::quant::MAX_SHIFT) {
        return (i32::MAX, crate::quant::MAX_SHIFT);
    }
    (q_fixed as i32, e as i8)
}

/// Quantises `net` to int8 for `set`, calibrating activation ranges on `calibration`.
///
/// Weights: symmetric per output channel, except the last layer, which
/// shares one scale so its accumulators compare directly; rounded with
/// error feedback over the calibration inputs (GPTQ-style), then bias
/// corrected. Activations: asymmetric per tensor over the min and max seen
/// in calibration (clipping to a percentile, tried, lowers agreement).
pub fn quantize(
    net: &FloatNetwork,
    set: ActionSet,
    calibration: &[Observation],
) -> Result<QuantNetwork, BuildError> {
    check_float_shape(net, set)?;
    if calibration.is_empty() {
        return Err(BuildError::EmptyCalibration);
    }
    let ranges = Ranges::calibrate(net, calibration);
    quantize_with_ranges(net, set, calibration, &ranges)
}

/// The value ranges int8 tensors are quantised over: the `(min, max)` seen
/// of each observation feature and of each hidden layer's output tensor
/// ([`choose_quant`] widens each to hold 0). A feature with `min == max`
/// was constant.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranges {
    /// Per observation feature.
    pub input: Vec<(f32, f32)>,
    /// Per hidden layer (every layer but the last), over the whole tensor.
    pub hidden: Vec<(f32, f32)>,
}

impl Ranges {
    /// The ranges of what `net` sees and computes on `calibration`.
    pub fn calibrate(net: &FloatNetwork, calibration: &[Observation]) -> Ranges {
        let hidden_acts = calibration.iter().flat_map(|o| {
            let mut a = net.activations(&o.0);
            a.pop();
            a
        });
        let width = net.layers.first().map_or(0, |l| l.in_len).min(OBS_LEN);
        Ranges::of(
            width,
            calibration.iter().map(|o| &o.0[..width]),
            hidden_acts,
            net.layers.len().saturating_sub(1),
        )
    }

    /// The ranges of `inputs` (each an observation's first `width`
    /// features) and of `hidden` (each sample's hidden layers, `n_hidden`
    /// of them in turn).
    pub fn of<'a, H: AsRef<[f32]>>(
        width: usize,
        inputs: impl Iterator<Item = &'a [f32]>,
        hidden: impl Iterator<Item = H>,
        n_hidden: usize,
    ) -> Ranges {
        let widen = |r: &mut (f32, f32), v: f32| *r = (r.0.min(v), r.1.max(v));
        let empty = (f32::INFINITY, f32::NEG_INFINITY);
        let mut input = vec![empty; width];
        for x in inputs {
            for (r, &v) in input.iter_mut().zip(x) {
                widen(r, v);
            }
        }
        let mut out = vec![empty; n_hidden];
        for (k, h) in hidden.enumerate() {
            if let Some(r) = out.get_mut(k % n_hidden.max(1)) {
                h.as_ref().iter().for_each(|&v| widen(r, v));
            }
        }
        let unseen = |r: (f32, f32)| if r.0 > r.1 { (0.0, 0.0) } else { r };
        Ranges {
            input: input.into_iter().map(unseen).collect(),
            hidden: out.into_iter().map(unseen).collect(),
        }
    }
}

/// As [`quantize`], with the activation ranges given rather than measured
/// (quantisation-aware training fixes them before it trains on them);
/// `calibration` still drives the weight rounding and bias correction.
pub fn quantize_with_ranges(
    net: &FloatNetwork,
    set: ActionSet,
    calibration: &[Observation],
    ranges: &Ranges,
) -> Result<QuantNetwork, BuildError> {
    check_float_shape(net, set)?;
    if calibration.is_empty() {
        return Err(BuildError::EmptyCalibration);
    }
    if ranges.input.len() != net.layers[0].in_len || ranges.hidden.len() + 1 != net.layers.len() {
        return Err(BuildError::RangeCount {
            input: ranges.input.len(),
            hidden: ranges.hidden.len(),
        });
    }
    let acts: Vec<Vec<Vec<f32>>> = calibration.iter().map(|o| net.activations(&o.0)).collect();
    let input: Vec<QuantParams> = ranges
        .input
        .iter()
        .map(|&(lo, hi)| choose_quant(lo, hi))
        .collect();
    let n = net.layers.len();
    // The first layer sees the input scales folded into its weights, so its
    // own input scale is 1.
    let mut s_in = 1.0f32;
    let mut layers = Vec::with_capacity(n);
    for (idx, fl) in net.layers.iter().enumerate() {
        let last = idx + 1 == n;
        if acts.iter().any(|a| a[idx].iter().any(|v| !v.is_finite())) {
            return Err(BuildError::NonFinite { layer: idx });
        }
        let folded: Vec<f32>;
        let float_weights: &[f32] = if idx == 0 {
            folded = fl
                .weights
                .chunks_exact(fl.in_len)
                .flat_map(|row| row.iter().zip(&input).map(|(w, q)| w * q.scale))
                .collect();
            &folded
        } else {
            &fl.weights
        };
        let row_max: Vec<f32> = float_weights
            .chunks_exact(fl.in_len)
            .map(|row| row.iter().fold(0.0f32, |m, w| m.max(w.abs())))
            .collect();
        let weight_scales: Vec<f32> = if last {
            let all = row_max.iter().fold(0.0f32, |m, v| m.max(*v));
            vec![if all > 0.0 { all / 127.0 } else { 1.0 }; fl.out_len]
        } else {
            row_max
                .iter()
                .map(|&m| if m > 0.0 { m / 127.0 } else { 1.0 })
                .collect()
        };
        // The layer's input in the units its int8 weights multiply: the
        // centred integer input `x_i / s_i` for the first layer, the float
        // activation after.
        let inputs: Vec<Vec<f64>> = if idx == 0 {
            calibration
                .iter()
                .map(|o| {
                    o.0.iter()
                        .zip(&input)
                        .map(|(&x, q)| f64::from(x) / f64::from(q.scale))
                        .collect()
                })
                .collect()
        } else {
            acts.iter()
                .map(|a| a[idx - 1].iter().map(|&v| f64::from(v)).collect())
                .collect()
        };
        let u = inverse_cholesky(&covariance(&inputs, fl.in_len));
        let weights: Vec<i8> = float_weights
            .chunks_exact(fl.in_len)
            .zip(&weight_scales)
            .flat_map(|(row, &s)| round_row(row, s, u.as_ref()))
            .collect();
        // Bias correction (Nagel et al., 2019): rounding the weights shifts
        // each output by `sum_i (W_q - W)[c, i] E[x_i]`, which does not
        // average out behind a ReLU, whose inputs are all non-negative. The
        // calibration mean of the layer's input removes that shift.
        let mean_in: Vec<f64> = (0..fl.in_len)
            .map(|i| {
                let sum: f64 = if idx == 0 {
                    calibration.iter().map(|o| f64::from(o.0[i])).sum()
                } else {
                    acts.iter().map(|a| f64::from(a[idx - 1][i])).sum()
                };
                sum / calibration.len() as f64
            })
            .collect();
        let fold = |i: usize| {
            if idx == 0 {
                f64::from(input[i].scale)
            } else {
                1.0
            }
        };
        let corrected: Vec<f64> = (0..fl.out_len)
            .map(|c| {
                let shift: f64 = (0..fl.in_len)
                    .map(|i| {
                        let w_eff = f64::from(weights[c * fl.in_len + i])
                            * f64::from(weight_scales[c])
                            / fold(i);
                        (w_eff - f64::from(fl.weights[c * fl.in_len + i])) * mean_in[i]
                    })
                    .sum();
                f64::from(fl.bias[c]) - shift
            })
            .collect();
        let bias = corrected
            .iter()
            .zip(&weight_scales)
            .map(|(b, s)| {
                let q = (*b / (f64::from(s_in) * f64::from(*s))).round();
                q.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
            })
            .collect();
        let (output, multipliers, shifts) = if last {
            let q_scale = s_in * weight_scales[0];
            (
                QuantParams {
                    scale: q_scale,
                    zero_point: 0,
                },
                Vec::new(),
                Vec::new(),
            )
        } else {
            let (lo, hi) = ranges.hidden[idx];
            let out = choose_quant(lo, hi);
            let (m, s): (Vec<i32>, Vec<i8>) = weight_scales
                .iter()
                .map(|sw| {
                    quantize_multiplier(f64::from(s_in) * f64::from(*sw) / f64::from(out.scale))
                })
                .unzip();
            (out, m, s)
        };
        s_in = output.scale;
        layers.push(QuantLayer {
            in_len: fl.in_len,
            out_len: fl.out_len,
            relu: fl.relu,
            weights,
            weight_scales,
            bias,
            multipliers,
            shifts,
            output,
        });
    }
    Ok(QuantNetwork {
        action_set: set,
        input,
        layers,
    })
}

fn check_float_shape(net: &FloatNetwork, set: ActionSet) -> Result<(), BuildError> {
    let n = net.layers.len();
    if n == 0 || n > MAX_LAYERS {
        return Err(BuildError::LayerCount { found: n });
    }
    let mut fed = net.layers[0].in_len;
    if Contract::of_len(fed).is_none() {
        return Err(BuildError::InputWidth { found: fed });
    }
    for (idx, l) in net.layers.iter().enumerate() {
        if l.in_len != fed {
            return Err(BuildError::ShapeMismatch {
                layer: idx,
                expected: fed,
                found: l.in_len,
            });
        }
        if l.out_len == 0 || l.out_len > MAX_WIDTH {
            return Err(BuildError::BadWidth {
                layer: idx,
                width: l.out_len,
            });
        }
        if l.weights.len() != l.in_len * l.out_len || l.bias.len() != l.out_len {
            return Err(BuildError::BadArrays { layer: idx });
        }
        if l.weights.iter().chain(&l.bias).any(|v| !v.is_finite()) {
            return Err(BuildError::NonFinite { layer: idx });
        }
        if idx + 1 == n && l.relu {
            return Err(BuildError::BadArrays { layer: idx });
        }
        fed = l.out_len;
    }
    if fed != set.len() {
        return Err(BuildError::OutputMismatch {
            expected: set.len(),
            found: fed,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::sample_observations;
    use crate::limits::MAX_WIDTH;

    #[test]
    fn multiplier_roundtrip() {
        for m in [0.75, 0.5, 0.999_999_999, 1e-3, 3.0, 1e-12] {
            let (q, s) = quantize_multiplier(m);
            let back = f64::from(q) / 2f64.powi(31) * 2f64.powi(i32::from(s));
            if m > 1e-9 {
                assert!(q >= crate::quant::MIN_MULTIPLIER, "{m}: {q}");
                assert!((back - m).abs() / m < 1e-9, "{m} -> {back}");
            } else {
                assert_eq!((q, s), (0, 0));
            }
        }
        assert_eq!(quantize_multiplier(0.0), (0, 0));
        assert_eq!(quantize_multiplier(f64::NAN), (0, 0));
    }

    #[test]
    fn choose_quant_holds_zero_exactly() {
        let q = choose_quant(0.0, 2.55);
        assert_eq!(q.zero_point, -128);
        assert!((q.scale - 0.01).abs() < 1e-7);
        // 127.5 steps below zero round half away from zero to a zero point of -1.
        let q = choose_quant(-1.0, 1.0);
        assert_eq!(q.zero_point, -1);
        let q = choose_quant(0.0, 0.0);
        assert_eq!(q.scale, 1.0);
    }

    #[test]
    fn builder_refuses_bad_networks() {
        let net = FloatNetwork::random(&FloatNetwork::default_shape(ActionSet::Paper), 1);
        let obs = sample_observations(1, 10);
        assert_eq!(
            quantize(&net, ActionSet::Paper, &[]),
            Err(BuildError::EmptyCalibration)
        );
        assert_eq!(
            quantize(&net, ActionSet::WithHold, &obs),
            Err(BuildError::OutputMismatch {
                expected: 7,
                found: 6
            })
        );
        let mut bad = net.clone();
        bad.layers[1].weights[3] = f32::NAN;
        assert_eq!(
            quantize(&bad, ActionSet::Paper, &obs),
            Err(BuildError::NonFinite { layer: 1 })
        );
        let wide = FloatNetwork::random(&[OBS_LEN, MAX_WIDTH + 1, 6], 1);
        assert_eq!(
            quantize(&wide, ActionSet::Paper, &obs),
            Err(BuildError::BadWidth {
                layer: 0,
                width: MAX_WIDTH + 1
            })
        );
    }
}
