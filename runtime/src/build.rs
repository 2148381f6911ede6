//! The host side of the runtime (feature `std`): float networks, the
//! quantiser and blob writer the trainer exports through, and the reference
//! integer arithmetic the tests hold the runtime to.
//!
//! Exporting a trained network is three calls:
//!
//! ```
//! use runtime::build::{quantize, sample_observations, BlobMetadata, FloatNetwork};
//! use runtime::ActionSet;
//! // The trainer fills the float layers from its own weights instead.
//! let net = FloatNetwork::random(&FloatNetwork::default_shape(ActionSet::Paper), 7);
//! let calibration = sample_observations(1, 500); // or observations from replay
//! let qnet = quantize(&net, ActionSet::Paper, &calibration).unwrap();
//! let bytes = qnet.to_blob(&BlobMetadata::new("paper-n3", 100_000, "tfdqn-trainer 0.1.0"));
//! assert!(runtime::Blob::load(&bytes).is_ok());
//! ```
//!
//! A dueling head (`Q = V + A - mean(A)`) becomes one dense layer with
//! [`fold_dueling`] before quantisation, so the runtime never knows about it.

use core::fmt;

use crate::action::ActionSet;
use crate::limits::{DEFAULT_HIDDEN, MAX_LAYERS, MAX_WIDTH};
use crate::observation::{encode, Observation, OBS_LEN, OBS_SPEC_ID};
use crate::perception::{Arena, Obstacle, Perception, VehicleSpec};
use crate::tracker::Tracker;
use crate::wire::{self, Body, Header, InputQuant, Metadata, QuantParams, CRC32};

/// The seeded generator the host side draws weights and samples from.
pub use base::SplitMix64;

/// Why a network could not be turned into a blob.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum BuildError {
    /// No calibration observations were given.
    EmptyCalibration,
    /// The network has no layers or more than [`MAX_LAYERS`].
    LayerCount {
        /// Layers in the network.
        found: usize,
    },
    /// A layer's input does not match what feeds it.
    ShapeMismatch {
        /// Layer index.
        layer: usize,
        /// Width that feeds it.
        expected: usize,
        /// Its input width.
        found: usize,
    },
    /// A layer is wider than [`MAX_WIDTH`] or has a zero width.
    BadWidth {
        /// Layer index.
        layer: usize,
        /// The width.
        width: usize,
    },
    /// The last layer's width is not the number of actions.
    OutputMismatch {
        /// Actions in the set.
        expected: usize,
        /// Width of the last layer.
        found: usize,
    },
    /// A weight, a bias or an activation is NaN or infinite.
    NonFinite {
        /// Layer index.
        layer: usize,
    },
    /// A layer's arrays do not have the lengths its shape says.
    BadArrays {
        /// Layer index.
        layer: usize,
    },
    /// Given ranges that are not one per feature and one per hidden layer.
    RangeCount {
        /// Input ranges given.
        input: usize,
        /// Hidden-layer ranges given.
        hidden: usize,
    },
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            BuildError::EmptyCalibration => write!(f, "no calibration observations"),
            BuildError::LayerCount { found } => {
                write!(
                    f,
                    "network has {found} layers, the runtime holds 1 to {MAX_LAYERS}"
                )
            }
            BuildError::ShapeMismatch {
                layer,
                expected,
                found,
            } => {
                write!(
                    f,
                    "layer {layer} takes {found} inputs but is fed {expected}"
                )
            }
            BuildError::BadWidth { layer, width } => {
                write!(f, "layer {layer} width {width} is outside 1..={MAX_WIDTH}")
            }
            BuildError::OutputMismatch { expected, found } => {
                write!(
                    f,
                    "last layer has {found} outputs, the action set has {expected}"
                )
            }
            BuildError::NonFinite { layer } => write!(f, "layer {layer} has a non-finite value"),
            BuildError::BadArrays { layer } => {
                write!(f, "layer {layer} arrays do not match its shape")
            }
            BuildError::RangeCount { input, hidden } => write!(
                f,
                "{input} input and {hidden} hidden-layer ranges given, \
                 the network needs {OBS_LEN} and one per hidden layer"
            ),
        }
    }
}

impl std::error::Error for BuildError {}

/// A float dense layer: `y = W x + b`, then ReLU if `relu`.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatLayer {
    /// Inputs.
    pub in_len: usize,
    /// Outputs.
    pub out_len: usize,
    /// `out_len * in_len` weights, row-major by output.
    pub weights: Vec<f32>,
    /// `out_len` biases.
    pub bias: Vec<f32>,
    /// Whether a ReLU follows.
    pub relu: bool,
}

impl FloatLayer {
    /// `W x + b`, then ReLU if the layer has one.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        self.weights
            .chunks_exact(self.in_len.max(1))
            .zip(&self.bias)
            .map(|(row, b)| {
                let y = row.iter().zip(x).map(|(w, x)| w * x).sum::<f32>() + b;
                if self.relu {
                    y.max(0.0)
                } else {
                    y
                }
            })
            .collect()
    }
}

/// Folds a dueling head into one linear layer.
///
/// `Q_a = V + A_a - mean_b A_b` is linear in the shared hidden layer when V
/// and A are, so `W_q[a] = W_v + W_a[a] - mean_b W_a[b]` and likewise for the
/// bias. `value` has one output, `advantage` one per action, both the same
/// input; neither may have a ReLU.
pub fn fold_dueling(value: &FloatLayer, advantage: &FloatLayer) -> Result<FloatLayer, BuildError> {
    let n = advantage.in_len;
    if value.out_len != 1 || value.in_len != n {
        return Err(BuildError::ShapeMismatch {
            layer: 0,
            expected: n,
            found: value.in_len,
        });
    }
    if value.relu || advantage.relu || advantage.out_len == 0 {
        return Err(BuildError::BadArrays { layer: 0 });
    }
    let k = advantage.out_len as f32;
    let mut mean_w = vec![0.0f32; n];
    for row in advantage.weights.chunks_exact(n.max(1)) {
        for (m, w) in mean_w.iter_mut().zip(row) {
            *m += w / k;
        }
    }
    let mean_b = advantage.bias.iter().sum::<f32>() / k;
    let mut weights = Vec::with_capacity(advantage.weights.len());
    for row in advantage.weights.chunks_exact(n.max(1)) {
        for ((w, v), m) in row.iter().zip(&value.weights).zip(&mean_w) {
            weights.push(v + w - m);
        }
    }
    let bias = advantage
        .bias
        .iter()
        .map(|b| value.bias[0] + b - mean_b)
        .collect();
    Ok(FloatLayer {
        in_len: n,
        out_len: advantage.out_len,
        weights,
        bias,
        relu: false,
    })
}

/// A float multi-layer perceptron, the network the trainer learns.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatNetwork {
    /// Layers, input first.
    pub layers: Vec<FloatLayer>,
}

impl FloatNetwork {
    /// `[OBS_LEN, DEFAULT_HIDDEN..., actions]`: the default network's widths.
    pub fn default_shape(set: ActionSet) -> Vec<usize> {
        let mut shape = vec![OBS_LEN];
        shape.extend_from_slice(&DEFAULT_HIDDEN);
        shape.push(set.len());
        shape
    }

    /// Random He-uniform weights for widths `shape` (ReLU between layers, none after the last).
    pub fn random(shape: &[usize], seed: u64) -> FloatNetwork {
        let mut rng = SplitMix64::new(seed);
        let n = shape.len().saturating_sub(1);
        let layers = (0..n)
            .map(|i| {
                let (in_len, out_len) = (shape[i], shape[i + 1]);
                let limit = (6.0 / in_len.max(1) as f32).sqrt();
                FloatLayer {
                    in_len,
                    out_len,
                    weights: (0..in_len * out_len)
                        .map(|_| rng.range_f32(-limit, limit))
                        .collect(),
                    bias: (0..out_len).map(|_| rng.range_f32(-0.1, 0.1)).collect(),
                    relu: i + 1 < n,
                }
            })
            .collect();
        FloatNetwork { layers }
    }

    /// The network's outputs (the float Q-values) for `x`.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        self.activations(x).pop().unwrap_or_default()
    }

    /// Every layer's output for `x`, input layer first.
    pub fn activations(&self, x: &[f32]) -> Vec<Vec<f32>> {
        let mut out: Vec<Vec<f32>> = Vec::with_capacity(self.layers.len());
        for layer in &self.layers {
            let y = layer.forward(out.last().map_or(x, Vec::as_slice));
            out.push(y);
        }
        out
    }
}

/// Index of the largest value, ties to the lowest index (as the runtime).
pub fn argmax_f32(q: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in q.iter().enumerate() {
        if *v > q[best] {
            best = i;
        }
    }
    best
}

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
    /// have these scales folded in (see [`wire::InputQuant`]).
    pub input: Vec<QuantParams>,
    /// Layers, input first.
    pub layers: Vec<QuantLayer>,
}

/// Provenance written into a blob.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BlobMetadata {
    /// Scenario the network was trained on.
    pub scenario: String,
    /// Environment steps of training.
    pub training_steps: u64,
    /// Name and version of the writing tool.
    pub tool_version: String,
}

impl BlobMetadata {
    /// Metadata from its three fields.
    pub fn new(scenario: &str, training_steps: u64, tool_version: &str) -> BlobMetadata {
        BlobMetadata {
            scenario: scenario.to_owned(),
            training_steps,
            tool_version: tool_version.to_owned(),
        }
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

/// `E[(x - mean)(x - mean)^T]` of `rows` (each `n` long), row-major.
fn covariance(rows: &[Vec<f64>], n: usize) -> Vec<f64> {
    let count = rows.len().max(1) as f64;
    let mut mean = vec![0.0f64; n];
    for r in rows {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += v / count;
        }
    }
    let mut cov = vec![0.0f64; n * n];
    let mut centred = vec![0.0f64; n];
    for r in rows {
        for ((c, v), m) in centred.iter_mut().zip(r).zip(&mean) {
            *c = v - m;
        }
        for (i, &ci) in centred.iter().enumerate() {
            if ci == 0.0 {
                continue;
            }
            for (dst, &cj) in cov[i * n..(i + 1) * n].iter_mut().zip(&centred) {
                *dst += ci * cj / count;
            }
        }
    }
    cov
}

/// The upper Cholesky factor `U` of the inverse of `cov` (dampened by one
/// percent of its mean diagonal so it is positive definite), `cov^-1 = U^T U`,
/// row-major: what [`round_row`] walks along. `None` if it still is not.
fn inverse_cholesky(cov: &[f64], n: usize) -> Option<Vec<f64>> {
    let mean_diag = (0..n).map(|i| cov[i * n + i]).sum::<f64>() / n.max(1) as f64;
    let damp = 0.01 * mean_diag.max(1e-12);
    let mut h: Vec<f64> = cov.to_vec();
    for i in 0..n {
        h[i * n + i] += damp;
    }
    // Lower Cholesky L of h, then L^-1, then cov^-1 = L^-T L^-1.
    let mut l = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let dot: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            if i == j {
                let d = h[i * n + i] - dot;
                if d <= 0.0 || !d.is_finite() {
                    return None;
                }
                l[i * n + i] = d.sqrt();
            } else {
                l[i * n + j] = (h[i * n + j] - dot) / l[j * n + j];
            }
        }
    }
    let mut linv = vec![0.0f64; n * n];
    for i in 0..n {
        linv[i * n + i] = 1.0 / l[i * n + i];
        for j in 0..i {
            let dot: f64 = (j..i).map(|k| l[i * n + k] * linv[k * n + j]).sum();
            linv[i * n + j] = -dot / l[i * n + i];
        }
    }
    let mut inv = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..n {
            inv[i * n + j] = (i.max(j)..n)
                .map(|k| linv[k * n + i] * linv[k * n + j])
                .sum();
        }
    }
    // Upper Cholesky of inv, inv = U^T U: row i of U spreads the rounding
    // error of weight i over the weights after it.
    let mut u = vec![0.0f64; n * n];
    for i in 0..n {
        for j in i..n {
            let dot: f64 = (0..i).map(|k| u[k * n + i] * u[k * n + j]).sum();
            if i == j {
                let d = inv[i * n + i] - dot;
                if d <= 0.0 || !d.is_finite() {
                    return None;
                }
                u[i * n + i] = d.sqrt();
            } else {
                u[i * n + j] = (inv[i * n + j] - dot) / u[i * n + i];
            }
        }
    }
    Some(u)
}

/// One channel's int8 weights for the float row `row` at scale `scale`.
///
/// With `u` (from [`inverse_cholesky`] of the input covariance), each weight
/// is rounded in turn and its rounding error is spread over the weights not
/// yet rounded so as to keep the variance of the channel's output error
/// `sum_i (q_i s - w_i) x_i` over the calibration inputs small (Optimal
/// Brain Quantisation as in GPTQ, Frantar et al., 2023). The mean of that
/// error is the bias correction's job. Without `u`, rounding to nearest.
fn round_row(row: &[f32], scale: f32, u: Option<&[f64]>) -> Vec<i8> {
    let n = row.len();
    let s = f64::from(scale);
    let mut w: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
    let mut q = vec![0i8; n];
    for i in 0..n {
        let qi = (w[i] / s).round().clamp(-127.0, 127.0);
        q[i] = qi as i8;
        if let Some(u) = u {
            let e = (w[i] - qi * s) / u[i * n + i];
            for j in i + 1..n {
                w[j] -= e * u[i * n + j];
            }
        }
    }
    q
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
        Ranges::of(
            calibration.iter().map(|o| &o.0[..]),
            hidden_acts,
            net.layers.len().saturating_sub(1),
        )
    }

    /// The ranges of `inputs` (each an observation) and of `hidden` (each
    /// sample's hidden layers, `n_hidden` of them in turn).
    pub fn of<'a, H: AsRef<[f32]>>(
        inputs: impl Iterator<Item = &'a [f32]>,
        hidden: impl Iterator<Item = H>,
        n_hidden: usize,
    ) -> Ranges {
        let widen = |r: &mut (f32, f32), v: f32| *r = (r.0.min(v), r.1.max(v));
        let empty = (f32::INFINITY, f32::NEG_INFINITY);
        let mut input = vec![empty; OBS_LEN];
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
    if ranges.input.len() != OBS_LEN || ranges.hidden.len() + 1 != net.layers.len() {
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
        let u = inverse_cholesky(&covariance(&inputs, fl.in_len), fl.in_len);
        let weights: Vec<i8> = float_weights
            .chunks_exact(fl.in_len)
            .zip(&weight_scales)
            .flat_map(|(row, &s)| round_row(row, s, u.as_deref()))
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
    let mut fed = OBS_LEN;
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

/// Serialises any body (valid or not) with its CRC: the one blob writer.
///
/// Tests use it directly to make blobs the builder never would.
pub fn write_blob(body: &Body<'_, &[wire::Layer<'_>]>) -> Vec<u8> {
    // Serialising into a Vec cannot fail for these types.
    postcard::to_stdvec_crc32(body, CRC32.digest()).unwrap_or_default()
}

/// The byte arrays of one layer, owned, for [`wire::Layer`] to borrow.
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
        let layers: Vec<wire::Layer<'_>> = self
            .layers
            .iter()
            .zip(&bytes)
            .map(|(l, b)| wire::Layer {
                kind: wire::LayerKind::Dense as u8,
                activation: if l.relu {
                    wire::Activation::Relu
                } else {
                    wire::Activation::Identity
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
                magic: wire::MAGIC,
                version: wire::FORMAT_VERSION,
                spec_id: OBS_SPEC_ID,
                obs_len: OBS_LEN as u16,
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
            },
        })
    }

    /// Multiply-accumulates per decision.
    pub fn macs(&self) -> usize {
        self.layers.iter().map(|l| l.in_len * l.out_len).sum()
    }
}

/// The reference integer arithmetic, written once, plainly, from the TFLM
/// reference kernels, independently of the runtime's code. Tests hold the
/// runtime to it bit for bit.
pub mod reference {
    use super::QuantNetwork;

    /// gemmlowp `SaturatingRoundingDoublingHighMul`, in i128: add one half
    /// (one half less one unit below zero), divide by 2^31 towards zero,
    /// saturate.
    pub fn srdhm(a: i32, b: i32) -> i32 {
        let ab = i128::from(a) * i128::from(b);
        let half = 1i128 << 30;
        let r = if ab >= 0 {
            (ab + half) >> 31
        } else {
            -((-ab + half - 1) >> 31)
        };
        r.clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32
    }

    /// `x / 2^e` rounded half away from zero.
    pub fn rdbp(x: i32, e: u32) -> i32 {
        let e = e.min(31);
        if e == 0 {
            return x;
        }
        let d = 1i128 << e;
        let x = i128::from(x);
        let r = if x >= 0 {
            (x + d / 2) / d
        } else {
            -((-x + d / 2) / d)
        };
        r as i32
    }

    /// TFLM `MultiplyByQuantizedMultiplier`, the left shift saturating.
    pub fn mbqm(x: i32, multiplier: i32, shift: i8) -> i32 {
        let (left, right) = if shift > 0 {
            (shift as u32, 0)
        } else {
            (0, (-i32::from(shift)) as u32)
        };
        let shifted = (i128::from(x) * (1i128 << left))
            .clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32;
        rdbp(srdhm(shifted, multiplier), right)
    }

    /// `clamp(round(x / scale) + zp)`, NaN to the zero point (std's `round`,
    /// half away from zero, like libm's `roundf`).
    pub fn quantize(x: f32, scale: f32, zp: i8) -> i8 {
        let q = (x / scale).round() + f32::from(zp);
        if q.is_nan() {
            zp
        } else {
            q.clamp(-128.0, 127.0) as i8
        }
    }

    /// The last layer's accumulators for observation `obs`.
    pub fn q_values(net: &QuantNetwork, obs: &[f32]) -> Vec<i32> {
        // Each layer's input with its zero point (one per feature for the
        // observation, one per tensor after).
        let mut x: Vec<(i8, i8)> = obs
            .iter()
            .zip(&net.input)
            .map(|(&v, q)| (quantize(v, q.scale, q.zero_point), q.zero_point))
            .collect();
        let n = net.layers.len();
        for (idx, l) in net.layers.iter().enumerate() {
            let accs: Vec<i32> = (0..l.out_len)
                .map(|c| {
                    let mut acc = i64::from(l.bias[c]);
                    for (i, &(q, zp)) in x.iter().enumerate().take(l.in_len) {
                        acc +=
                            i64::from(l.weights[c * l.in_len + i]) * (i64::from(q) - i64::from(zp));
                    }
                    acc.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
                })
                .collect();
            if idx + 1 == n {
                return accs;
            }
            let out_zp = i32::from(l.output.zero_point);
            let lo = if l.relu { out_zp } else { -128 };
            x = accs
                .iter()
                .enumerate()
                .map(|(c, &acc)| {
                    let v = i64::from(mbqm(acc, l.multipliers[c], l.shifts[c])) + i64::from(out_zp);
                    (v.clamp(i64::from(lo), 127) as i8, l.output.zero_point)
                })
                .collect();
        }
        Vec::new()
    }
}

fn vehicle(rng: &mut SplitMix64, hold: bool) -> VehicleSpec {
    let h_min = rng.range_f32(1.0, 20.0);
    VehicleSpec {
        step_m: rng.range_f32(1.0, 5.0),
        h_min_m: h_min,
        h_max_m: h_min + rng.range_f32(10.0, 50.0),
        n_levels: 5 + rng.below(16) as u16,
        fov_half_angle_rad: rng.range_f32(30.0, 45.0).to_radians(),
        margin_m: rng.range_f32(0.0, 5.0),
        hold_enabled: hold,
    }
}

/// Observations of short random episodes in paper-like arenas: a target on a
/// random walk, a vehicle on a random walk, detections when the target is in
/// the footprint, 2 to 7 buildings. Used for calibration, tests and benches.
pub fn sample_observations(seed: u64, n: usize) -> Vec<Observation> {
    sample_perceptions(seed, n)
        .into_iter()
        .map(|(_, obs)| obs)
        .collect()
}

/// Like [`sample_observations`], also returning each perception.
pub fn sample_perceptions(seed: u64, n: usize) -> Vec<(Perception, Observation)> {
    const EPISODE: usize = 24;
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let side = rng.range_f32(100.0, 200.0);
        let hold = rng.next_f32() < 0.5;
        let spec = vehicle(&mut rng, hold);
        let mut uav = [rng.range_f32(0.0, side), rng.range_f32(0.0, side)];
        let mut level = rng.below(usize::from(spec.n_levels));
        let mut target = [rng.range_f32(0.0, side), rng.range_f32(0.0, side)];
        let heading = rng.below(4);
        let mut obstacles = heapless::Vec::new();
        for _ in 0..2 + rng.below(6) {
            let _ = obstacles.push(Obstacle::new(
                rng.range_f32(0.0, side),
                rng.range_f32(0.0, side),
                rng.range_f32(2.5, 10.0),
                rng.range_f32(1.0, 50.0),
            ));
        }
        let mut tracker = Tracker::new();
        for tick in 0..EPISODE as u32 {
            let alt = spec.h_min_m + spec.level_step_m() * level as f32;
            let rel = [target[0] - uav[0], target[1] - uav[1], -alt];
            let half = spec.fov_half_width_m(alt);
            let seen = rel[0].abs() <= half && rel[1].abs() <= half && rng.next_f32() < 0.9;
            let mut p = Perception::new(tick, [uav[0], uav[1], alt], Arena::square(side), spec);
            p.obstacles = obstacles.clone();
            // Half the episodes start near the target, so detections are common.
            p.target_from_uav_m = seen.then_some(rel);
            tracker.update(&p);
            let obs = encode(&p, &tracker);
            out.push((p, obs));
            if out.len() == n {
                break;
            }
            let d =
                [[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [1.0, 0.0]][(heading + rng.below(2)) % 4];
            target = [target[0] + d[0], target[1] + d[1]];
            match rng.below(6) {
                0 => uav[1] += spec.step_m,
                1 => uav[1] -= spec.step_m,
                2 => uav[0] -= spec.step_m,
                3 => uav[0] += spec.step_m,
                4 => level = (level + 1).min(usize::from(spec.n_levels) - 1),
                _ => level = level.saturating_sub(1),
            }
            // Pull the vehicle towards the target now and then, as a tracker would.
            if rng.next_f32() < 0.3 {
                uav = [0.5 * (uav[0] + target[0]), 0.5 * (uav[1] + target[1])];
            }
        }
    }
    out
}

/// The seed of the default network's random weights in benches and docs.
pub const DEFAULT_SEED: u64 = 0x7fd9;

/// A blob of the default shape with random weights, calibrated on sampled
/// observations: what benches and size budgets are measured on.
pub fn default_blob(set: ActionSet, seed: u64) -> (FloatNetwork, QuantNetwork, Vec<u8>) {
    let net = FloatNetwork::random(&FloatNetwork::default_shape(set), seed);
    let calibration = sample_observations(seed ^ 0xca1b, 2000);
    // The shape is the default one and the calibration is non-empty.
    let qnet = quantize(&net, set, &calibration).expect("default network quantises");
    let bytes = qnet.to_blob(&BlobMetadata::new(
        "random-weights",
        0,
        concat!("tfdqn-runtime ", env!("CARGO_PKG_VERSION")),
    ));
    (net, qnet, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blob::Blob;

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
    fn dueling_fold_matches_the_head() {
        let mut rng = SplitMix64::new(3);
        let mk = |out: usize, rng: &mut SplitMix64| FloatLayer {
            in_len: 5,
            out_len: out,
            weights: (0..5 * out).map(|_| rng.range_f32(-1.0, 1.0)).collect(),
            bias: (0..out).map(|_| rng.range_f32(-1.0, 1.0)).collect(),
            relu: false,
        };
        let (v, a) = (mk(1, &mut rng), mk(6, &mut rng));
        let q = fold_dueling(&v, &a).unwrap();
        let x: Vec<f32> = (0..5).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        let (vv, aa, qq) = (v.forward(&x), a.forward(&x), q.forward(&x));
        let mean = aa.iter().sum::<f32>() / 6.0;
        for i in 0..6 {
            assert!((qq[i] - (vv[0] + aa[i] - mean)).abs() < 1e-5);
        }
        assert!(fold_dueling(&a, &a).is_err());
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

    #[test]
    fn default_blob_loads_and_matches_the_reference() {
        let (_, qnet, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
        let blob = Blob::load(&bytes).unwrap();
        assert_eq!(blob.macs(), qnet.macs());
        assert_eq!(blob.macs(), OBS_LEN * 64 + 64 * 64 + 64 * 6);
        for obs in sample_observations(9, 200) {
            assert_eq!(
                blob.q_values(&obs).raw(),
                &reference::q_values(&qnet, &obs.0)[..]
            );
        }
    }
}
