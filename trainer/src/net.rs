//! The Q-network: an MLP over the runtime's observation, with an optional
//! dueling head, and its hand-written backward pass.
//!
//! The matrix products run on candle's CPU backend (`Tensor::matmul`, the
//! `gemm` crate); the element-wise parts (bias, ReLU, its mask, the dueling
//! combination) are plain loops over host vectors. For a 41-64-64-6 network
//! this measured faster than candle's autograd (`Var` + `backward`), whose
//! per-op graph bookkeeping dominates at these sizes (docs/experiments.md,
//! "Throughput").
//!
//! Weights are initialised by our own seeded generator, never by candle's
//! (its CPU device cannot be seeded): the same seed gives the same weights
//! bit for bit.

use candle_core::{Device, Tensor};
use runtime::format::QuantParams;
use runtime::host::{choose_quant, fold_dueling, FloatLayer, FloatNetwork, Ranges};
use world::rng::Rng;

/// `a (m x k) @ b (k x n)`, row-major host matrices, through candle.
pub fn matmul(a: &[f32], m: usize, k: usize, b: &Tensor) -> Vec<f32> {
    let ta = Tensor::from_slice(a, (m, k), &Device::Cpu).expect("shape matches data");
    ta.matmul(b)
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1())
        .expect("matmul of matching shapes")
}

/// `a^T @ b` with `a (m x k)`, `b (m x n)`: the weight gradient `x^T dz`.
pub fn matmul_tn(a: &[f32], m: usize, k: usize, b: &[f32], n: usize) -> Vec<f32> {
    let ta = Tensor::from_slice(a, (m, k), &Device::Cpu).expect("shape matches data");
    let tb = Tensor::from_slice(b, (m, n), &Device::Cpu).expect("shape matches data");
    ta.t()
        .and_then(|t| t.matmul(&tb))
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1())
        .expect("matmul of matching shapes")
}

/// The parameters of the Q-network, as host vectors (the master copy) and
/// candle tensors of the weight matrices (rebuilt after each update).
#[derive(Clone, Debug)]
pub struct QNet {
    /// Widths `[obs, hidden..., actions]`.
    pub shape: Vec<usize>,
    /// Whether the head is dueling.
    pub dueling: bool,
    /// Parameters in order: `W0, b0, W1, b1, ...`; `W` is `in x out`
    /// row-major. With a dueling head the last pair is the advantage head
    /// and one more pair (hidden -> 1) the value head.
    pub params: Vec<Vec<f32>>,
    /// `(rows, cols)` of each parameter (`(1, out)` for biases).
    pub dims: Vec<(usize, usize)>,
    /// Quantisation-aware training: when set, the forward pass sees the
    /// int8 network the exporter will write, with these activation ranges
    /// (see [`QNet::start_qat`]).
    pub fake_quant: Option<Ranges>,
    weights: Vec<Tensor>,
}

/// The largest factor [`QNet::equalize_units`] scales a unit by.
///
/// Training goes on after equalising, and Adam's steps do not scale with
/// a parameter: a unit scaled up by `c` has outgoing weights `c` times
/// smaller, which the same-sized steps then move `c` times faster. Uncapped
/// (gains up to 1e4), a fine-tune 3 -> 5 with 50 k quantisation-aware steps
/// collapsed from about 350 to 160 visible steps; capped at 4 it flew 408,
/// and not equalising at all 387. On paper-n3, seeds 0-3, 100 k steps:
/// 439.9 visible on average capped at 4, 433.8 uncapped, and 436.4 for the
/// float network exported through the rewrites, without quantisation-aware
/// training.
pub const EQUALIZE_MAX_GAIN: f32 = 4.0;

/// `x` through asymmetric int8 with parameters `q`: the runtime's own
/// rounding (`quantize_f32`), dequantised as `level * s - zp * s` with one
/// final rounding (computed exactly in f64, which is what `f32::mul_add`
/// gives, without its libm call).
fn fq_act(x: f32, q: QuantParams) -> f32 {
    let level = runtime::quant::quantize_f32(x, q.scale, q.zero_point);
    let offset = -f32::from(q.zero_point) * q.scale;
    (f64::from(level) * f64::from(q.scale) + f64::from(offset)) as f32
}

/// Symmetric int8 of `w` with scale `s` (`max |w| / 127` of its group).
fn fq_w(w: f32, s: f32) -> f32 {
    if s > 0.0 {
        (w / s).round().clamp(-127.0, 127.0) * s
    } else {
        w
    }
}

/// What the forward pass keeps for the backward pass.
#[derive(Clone, Debug)]
pub struct Cache {
    /// Batch size.
    pub batch: usize,
    /// The input of each dense layer (the observation, then post-ReLU activations).
    pub inputs: Vec<Vec<f32>>,
    /// Q-values, `batch x actions`.
    pub q: Vec<f32>,
}

impl QNet {
    /// A network of widths `shape` (at least `[in, out]`), seeded.
    ///
    /// Hidden layers: He-uniform weights, zero bias. Output layers: uniform
    /// weights a tenth of that, so initial Q-values are near zero.
    pub fn new(shape: &[usize], dueling: bool, seed: u64) -> QNet {
        assert!(
            shape.len() >= 2,
            "a network has an input and an output width"
        );
        let mut rng = Rng::new(seed ^ 0x1417_5EED);
        let n = shape.len() - 1;
        let mut params = Vec::new();
        let mut dims = Vec::new();
        let mut push = |rng: &mut Rng, fan_in: usize, out: usize, scale: f64| {
            let limit = (6.0 / fan_in as f64).sqrt() * scale;
            params.push(
                (0..fan_in * out)
                    .map(|_| rng.range_f64(-limit, limit) as f32)
                    .collect(),
            );
            dims.push((fan_in, out));
            params.push(vec![0.0; out]);
            dims.push((1, out));
        };
        for i in 0..n {
            let scale = if i + 1 == n { 0.1 } else { 1.0 };
            push(&mut rng, shape[i], shape[i + 1], scale);
        }
        if dueling {
            push(&mut rng, shape[n - 1], 1, 0.1);
        }
        let mut net = QNet {
            shape: shape.to_vec(),
            dueling,
            params,
            dims,
            fake_quant: None,
            weights: Vec::new(),
        };
        net.sync();
        net
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        *self.shape.last().expect("non-empty shape")
    }

    /// Dense layers of the trunk plus the head (the dueling value head not counted).
    fn n_layers(&self) -> usize {
        self.shape.len() - 1
    }

    /// Rebuild the weight tensors from the host parameters (after an update),
    /// fake-quantised when [`QNet::fake_quant`] is set.
    pub fn sync(&mut self) {
        let q = self.quantised_weights();
        self.weights = q
            .iter()
            .zip(self.dims.iter().step_by(2))
            .map(|(p, &(r, c))| {
                Tensor::from_slice(p, (r, c), &Device::Cpu).expect("dims match params")
            })
            .collect();
    }

    /// The weight matrices the forward pass uses: the parameters, or under
    /// quantisation-aware training the values the exporter's int8 weights
    /// stand for (straight-through: the gradient of these is applied to the
    /// parameters).
    ///
    /// Hidden layers: symmetric per output channel, `s = max |w| / 127`;
    /// the first layer in the runtime's folded domain (`w * s_i`, `s_i` the
    /// input feature's scale), leaving out constant features, which export
    /// folds into the bias. The head: one scale over the whole matrix (the
    /// runtime compares its accumulators directly); a dueling head's
    /// advantage weights are first centred over the moves, which leaves Q
    /// unchanged. The dueling value head stays float: it is the same for
    /// every move and is not exported.
    pub fn quantised_weights(&self) -> Vec<Vec<f32>> {
        let n = self.n_layers();
        let mut out: Vec<Vec<f32>> = self.params.iter().step_by(2).cloned().collect();
        let Some(ranges) = &self.fake_quant else {
            return out;
        };
        for (l, w) in out.iter_mut().enumerate().take(n) {
            let (fan_in, o) = self.dims[2 * l];
            if l + 1 == n {
                if self.dueling {
                    for row in w.chunks_exact_mut(o) {
                        let m = row.iter().sum::<f32>() / o as f32;
                        row.iter_mut().for_each(|v| *v -= m);
                    }
                }
                let s = w.iter().fold(0.0f32, |m, v| m.max(v.abs())) / 127.0;
                w.iter_mut().for_each(|v| *v = fq_w(*v, s));
                continue;
            }
            // The runtime's input scale of each column (0: a constant feature).
            let fold: Vec<f32> = (0..fan_in)
                .map(|i| match (l, ranges.input.get(i)) {
                    (0, Some(&(lo, hi))) if hi > lo => choose_quant(lo, hi).scale,
                    (0, _) => 0.0,
                    _ => 1.0,
                })
                .collect();
            for c in 0..o {
                let s =
                    (0..fan_in).fold(0.0f32, |m, i| m.max((w[i * o + c] * fold[i]).abs())) / 127.0;
                for (i, &f) in fold.iter().enumerate() {
                    if f > 0.0 {
                        w[i * o + c] = fq_w(w[i * o + c] * f, s) / f;
                    }
                }
            }
        }
        out
    }

    /// The network as it flies, in float: under quantisation-aware training
    /// its parameters replaced by [`QNet::quantised_weights`] and the fake
    /// quantisation dropped (the activations are then float again); any
    /// other network as it is. Fine-tuning starts from this: the float
    /// parameters under a quantisation-aware network are not a policy of
    /// their own (measured: they pick the flown network's move on only
    /// 56-88 % of calibration states, `agreement_unquantised`).
    pub fn snapped(&self) -> QNet {
        let mut net = self.clone();
        if self.fake_quant.is_some() {
            for (l, w) in self.quantised_weights().into_iter().enumerate() {
                net.params[2 * l] = w;
            }
            net.fake_quant = None;
            net.sync();
        }
        net
    }

    /// Scale hidden unit `j` of layer `l` by `c` (incoming weights and bias)
    /// and its outgoing weights by `1 / c`: the same function (ReLU is
    /// positively homogeneous).
    fn rescale_unit(&mut self, l: usize, j: usize, c: f32) {
        let (fan_in, out) = self.dims[2 * l];
        for i in 0..fan_in {
            self.params[2 * l][i * out + j] *= c;
        }
        self.params[2 * l + 1][j] *= c;
        let n = self.n_layers();
        let mut next = vec![l + 1];
        if self.dueling && l + 2 == n {
            next.push(n);
        }
        for m in next {
            let (_, o) = self.dims[2 * m];
            for v in &mut self.params[2 * m][j * o..(j + 1) * o] {
                *v /= c;
            }
        }
    }

    /// Bring every live hidden unit's range on `x` (`batch` observations)
    /// towards its layer's widest, layer by layer, keeping the function:
    /// export's [`crate::export::equalize`] done on the parameters, so that
    /// the one scale of each activation tensor serves all its units, but
    /// with each unit's gain capped at [`EQUALIZE_MAX_GAIN`].
    pub fn equalize_units(&mut self, x: &[f32], batch: usize) {
        let n = self.n_layers();
        for l in 0..n - 1 {
            let c = self.forward(x, batch);
            let out = self.shape[l + 1];
            let mut max = vec![0.0f32; out];
            for row in c.inputs[l + 1].chunks_exact(out) {
                for (m, v) in max.iter_mut().zip(row) {
                    *m = m.max(*v);
                }
            }
            let target = max.iter().cloned().fold(0.0f32, f32::max);
            for (j, &m) in max.iter().enumerate() {
                if target > 0.0 && m > target * 1e-4 {
                    self.rescale_unit(l, j, (target / m).min(EQUALIZE_MAX_GAIN));
                }
            }
        }
        self.sync();
    }

    /// Start quantisation-aware training: equalise the hidden units and fix
    /// the activation ranges on `x` (`batch` observations laid end to end,
    /// a sample of the replay buffer). From then on the forward pass is the
    /// exported int8 network's, in float.
    pub fn start_qat(&mut self, x: &[f32], batch: usize) {
        self.fake_quant = None;
        self.sync();
        self.equalize_units(x, batch);
        let c = self.forward(x, batch);
        let n_hidden = self.n_layers() - 1;
        let hidden = (0..batch).flat_map(|b| {
            c.inputs[1..=n_hidden]
                .iter()
                .zip(&self.shape[1..])
                .map(move |(h, &w)| &h[b * w..(b + 1) * w])
        });
        let k = self.shape[0];
        self.fake_quant = Some(Ranges::of(k, x.chunks_exact(k), hidden, n_hidden));
        self.sync();
    }

    /// Copy another network's parameters (same shape).
    pub fn copy_from(&mut self, other: &QNet) {
        self.params.clone_from(&other.params);
        self.fake_quant.clone_from(&other.fake_quant);
        self.sync();
    }

    /// Polyak average towards `other`: `p <- (1 - tau) p + tau o`.
    pub fn polyak_from(&mut self, other: &QNet, tau: f32) {
        for (p, o) in self.params.iter_mut().zip(&other.params) {
            for (x, y) in p.iter_mut().zip(o) {
                *x += tau * (y - *x);
            }
        }
        self.sync();
    }

    fn dense(&self, layer: usize, x: &[f32], batch: usize, relu: bool) -> Vec<f32> {
        let (fan_in, out) = self.dims[2 * layer];
        let mut y = matmul(x, batch, fan_in, &self.weights[layer]);
        let b = &self.params[2 * layer + 1];
        for row in y.chunks_exact_mut(out) {
            for (v, bias) in row.iter_mut().zip(b) {
                *v += bias;
                if relu && *v < 0.0 {
                    *v = 0.0;
                }
            }
        }
        y
    }

    /// Forward pass over `batch` observations laid end to end.
    pub fn forward(&self, x: &[f32], batch: usize) -> Cache {
        let n = self.n_layers();
        let mut inputs = Vec::with_capacity(n);
        let mut x0 = x.to_vec();
        if let Some(fq) = &self.fake_quant {
            let k = self.shape[0];
            // A feature that was constant is the constant export folds in.
            let params: Vec<Option<QuantParams>> = fq
                .input
                .iter()
                .map(|&(lo, hi)| (hi > lo).then(|| choose_quant(lo, hi)))
                .collect();
            for row in x0.chunks_exact_mut(k) {
                for ((v, q), &(lo, _)) in row.iter_mut().zip(&params).zip(&fq.input) {
                    *v = q.map_or(lo, |q| fq_act(*v, q));
                }
            }
        }
        inputs.push(x0);
        for l in 0..n - 1 {
            let mut h = self.dense(l, &inputs[l], batch, true);
            if let Some(fq) = &self.fake_quant {
                let (lo, hi) = fq.hidden[l];
                let q = choose_quant(lo, hi);
                h.iter_mut().for_each(|v| *v = fq_act(*v, q));
            }
            inputs.push(h);
        }
        let h = &inputs[n - 1];
        let mut q = self.dense(n - 1, h, batch, false);
        if self.dueling {
            let v = self.dense(n, h, batch, false);
            let a = self.n_actions();
            for (row, v) in q.chunks_exact_mut(a).zip(&v) {
                let mean = row.iter().sum::<f32>() / a as f32;
                for x in row.iter_mut() {
                    *x += v - mean;
                }
            }
        }
        Cache { batch, inputs, q }
    }

    /// Q-values only.
    pub fn q_values(&self, x: &[f32], batch: usize) -> Vec<f32> {
        self.forward(x, batch).q
    }

    /// Gradients of the loss for `dq = dL/dQ` (`batch x actions`), in the order of `params`.
    pub fn backward(&self, cache: &Cache, dq: &[f32]) -> Vec<Vec<f32>> {
        let b = cache.batch;
        let n = self.n_layers();
        let a = self.n_actions();
        let mut grads: Vec<Vec<f32>> = self.params.iter().map(|p| vec![0.0; p.len()]).collect();
        let colsum = |d: &[f32], out: usize| {
            let mut s = vec![0.0f32; out];
            for row in d.chunks_exact(out) {
                for (s, v) in s.iter_mut().zip(row) {
                    *s += v;
                }
            }
            s
        };
        let h = &cache.inputs[n - 1];
        let hw = self.shape[n - 1];
        // The head's output gradient, and for dueling the value head's.
        let mut head = vec![(n - 1, dq.to_vec(), a)];
        if self.dueling {
            let mut da = dq.to_vec();
            let mut dv = vec![0.0f32; b];
            for (row, dv) in da.chunks_exact_mut(a).zip(dv.iter_mut()) {
                let s: f32 = row.iter().sum();
                *dv = s;
                for x in row.iter_mut() {
                    *x -= s / a as f32;
                }
            }
            head = vec![(n - 1, da, a), (n, dv, 1)];
        }
        let mut dh = vec![0.0f32; b * hw];
        for (layer, d, out) in &head {
            grads[2 * layer] = matmul_tn(h, b, hw, d, *out);
            grads[2 * layer + 1] = colsum(d, *out);
            if n > 1 {
                let wt = self.weights[*layer].t().expect("2-d weight");
                let dx = matmul(d, b, *out, &wt.contiguous().expect("contiguous"));
                for (acc, v) in dh.iter_mut().zip(&dx) {
                    *acc += v;
                }
            }
        }
        for l in (0..n - 1).rev() {
            let out = self.shape[l + 1];
            let fan_in = self.shape[l];
            // ReLU: the post-activation is positive exactly where the pre-activation was.
            for (d, hv) in dh.iter_mut().zip(&cache.inputs[l + 1]) {
                if *hv <= 0.0 {
                    *d = 0.0;
                }
            }
            grads[2 * l] = matmul_tn(&cache.inputs[l], b, fan_in, &dh, out);
            grads[2 * l + 1] = colsum(&dh, out);
            if l > 0 {
                let wt = self.weights[l]
                    .t()
                    .and_then(|t| t.contiguous())
                    .expect("2-d weight");
                dh = matmul(&dh, b, out, &wt);
            }
        }
        grads
    }

    /// The float network the runtime's quantiser takes, the dueling head folded.
    pub fn to_float(&self) -> FloatNetwork {
        self.to_float_with(true, self.params.iter().step_by(2).cloned().collect())
    }

    /// The float network quantisation-aware training runs: the weights of
    /// [`QNet::quantised_weights`] (on the int8 grid export will pick) and,
    /// for a dueling head, the advantage layer alone (the value is the same
    /// for every move, so the argmax is unchanged).
    pub fn to_float_quantised(&self) -> FloatNetwork {
        self.to_float_with(false, self.quantised_weights())
    }

    /// The runtime's float network with weight matrices `w` (one per dense
    /// layer, in order), the dueling value folded in if `fold_value`.
    fn to_float_with(&self, fold_value: bool, w: Vec<Vec<f32>>) -> FloatNetwork {
        let n = self.n_layers();
        let layer = |idx: usize, relu: bool| {
            let (fan_in, out) = self.dims[2 * idx];
            let w = &w[idx];
            let mut weights = Vec::with_capacity(fan_in * out);
            for o in 0..out {
                for i in 0..fan_in {
                    weights.push(w[i * out + o]);
                }
            }
            FloatLayer {
                in_len: fan_in,
                out_len: out,
                weights,
                bias: self.params[2 * idx + 1].clone(),
                relu,
            }
        };
        let mut layers: Vec<FloatLayer> = (0..n - 1).map(|l| layer(l, true)).collect();
        let head = layer(n - 1, false);
        if self.dueling && fold_value {
            let value = layer(n, false);
            layers.push(fold_dueling(&value, &head).expect("the dueling heads share their input"));
        } else {
            layers.push(head);
        }
        FloatNetwork { layers }
    }
}

/// Adam (Kingma & Ba) with bias correction, moments kept in the open so a
/// checkpoint can hold them.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// First moments, one vector per parameter.
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
    /// Updates taken.
    pub t: u64,
}

impl Adam {
    /// Zero moments for `net`.
    pub fn new(net: &QNet) -> Adam {
        Adam {
            m: net.params.iter().map(|p| vec![0.0; p.len()]).collect(),
            v: net.params.iter().map(|p| vec![0.0; p.len()]).collect(),
            t: 0,
        }
    }

    /// One update of `net` with `grads` at learning rate `lr`.
    pub fn step(
        &mut self,
        net: &mut QNet,
        grads: &[Vec<f32>],
        lr: f64,
        beta1: f64,
        beta2: f64,
        eps: f64,
    ) {
        self.t += 1;
        let bc1 = 1.0 - beta1.powi(self.t.min(i32::MAX as u64) as i32);
        let bc2 = 1.0 - beta2.powi(self.t.min(i32::MAX as u64) as i32);
        let step = (lr * bc2.sqrt() / bc1) as f32;
        let (b1, b2, eps) = (beta1 as f32, beta2 as f32, (eps * bc2.sqrt()) as f32);
        for (((p, g), m), v) in net
            .params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= step * *m / (v.sqrt() + eps);
            }
        }
        net.sync();
    }
}

/// Global L2 norm of `grads`.
pub fn grad_norm(grads: &[Vec<f32>]) -> f64 {
    grads
        .iter()
        .flatten()
        .map(|g| f64::from(*g) * f64::from(*g))
        .sum::<f64>()
        .sqrt()
}

/// Scale `grads` down so their global norm is at most `max` (0: no clipping).
pub fn clip_grads(grads: &mut [Vec<f32>], max: f64) -> f64 {
    let norm = grad_norm(grads);
    if max > 0.0 && norm > max {
        let s = (max / norm) as f32;
        grads.iter_mut().flatten().for_each(|g| *g *= s);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loss(net: &QNet, x: &[f32], b: usize, coef: &[f32]) -> f64 {
        net.q_values(x, b)
            .iter()
            .zip(coef)
            .map(|(q, c)| f64::from(q * c))
            .sum()
    }

    /// The hand-written backward pass agrees with finite differences, plain and dueling.
    #[test]
    fn backward_matches_finite_differences() {
        for dueling in [false, true] {
            let net = QNet::new(&[5, 7, 6, 4], dueling, 3);
            let b = 3;
            let mut rng = Rng::new(9);
            let x: Vec<f32> = (0..b * 5)
                .map(|_| rng.range_f64(-1.0, 1.0) as f32)
                .collect();
            let coef: Vec<f32> = (0..b * 4)
                .map(|_| rng.range_f64(-1.0, 1.0) as f32)
                .collect();
            let cache = net.forward(&x, b);
            let grads = net.backward(&cache, &coef);
            for (pi, p) in net.params.iter().enumerate() {
                for j in (0..p.len()).step_by(3) {
                    let h = 1e-2f32;
                    let mut plus = net.clone();
                    plus.params[pi][j] += h;
                    plus.sync();
                    let mut minus = net.clone();
                    minus.params[pi][j] -= h;
                    minus.sync();
                    let fd = (loss(&plus, &x, b, &coef) - loss(&minus, &x, b, &coef))
                        / (2.0 * f64::from(h));
                    let g = f64::from(grads[pi][j]);
                    assert!(
                        (fd - g).abs() < 2e-3 + 1e-2 * g.abs(),
                        "dueling {dueling} param {pi}[{j}]: fd {fd} vs {g}"
                    );
                }
            }
        }
    }

    /// Folding the dueling head at export keeps the Q-values.
    #[test]
    fn dueling_fold_keeps_q() {
        let mut net = QNet::new(&[6, 8, 5], true, 1);
        // Make the value head matter.
        net.params[5].iter_mut().for_each(|b| *b = 0.7);
        net.sync();
        let x: Vec<f32> = (0..6).map(|i| i as f32 * 0.1 - 0.2).collect();
        let q = net.q_values(&x, 1);
        let f = net.to_float().forward(&x);
        for (a, b) in q.iter().zip(&f) {
            assert!((a - b).abs() < 1e-5, "{q:?} vs {f:?}");
        }
    }

    #[test]
    fn same_seed_same_weights() {
        let a = QNet::new(&[41, 64, 64, 6], false, 7);
        let b = QNet::new(&[41, 64, 64, 6], false, 7);
        let c = QNet::new(&[41, 64, 64, 6], false, 8);
        assert_eq!(a.params, b.params);
        assert_ne!(a.params, c.params);
    }

    #[test]
    fn adam_descends_a_quadratic() {
        let mut net = QNet::new(&[1, 1], false, 0);
        net.params[0][0] = 3.0;
        net.sync();
        let mut adam = Adam::new(&net);
        for _ in 0..500 {
            let g = vec![vec![2.0 * net.params[0][0]], vec![0.0]];
            adam.step(&mut net, &g, 0.05, 0.9, 0.999, 1e-8);
        }
        assert!(net.params[0][0].abs() < 0.05, "{}", net.params[0][0]);
    }
}
