//! The float networks the trainer learns ([`FloatNetwork`], [`FloatLayer`])
//! and the dueling fold that turns a value and an advantage head into one
//! layer, so the runtime never knows about dueling.

use crate::action::ActionSet;
use crate::limits::DEFAULT_HIDDEN;
use crate::observation::Contract;

use super::{BuildError, SplitMix64};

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
        // A plain loop rather than nalgebra's gemv on purpose: calibration
        // ranges are the exact min and max of these f32 outputs, so another
        // summation order would move quantisation scales and the blob bytes.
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
    /// `[contract v1's length, DEFAULT_HIDDEN..., actions]`: the default
    /// network's widths.
    pub fn default_shape(set: ActionSet) -> Vec<usize> {
        let mut shape = vec![Contract::V1.len()];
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
