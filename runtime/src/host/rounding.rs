//! GPTQ-style weight rounding: each channel's weights are rounded in turn,
//! each rounding error spread over the weights not yet rounded through the
//! inverse covariance of the layer's calibration inputs.

/// `E[(x - mean)(x - mean)^T]` of `rows` (each `n` long), row-major.
pub(super) fn covariance(rows: &[Vec<f64>], n: usize) -> Vec<f64> {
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
pub(super) fn inverse_cholesky(cov: &[f64], n: usize) -> Option<Vec<f64>> {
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
pub(super) fn round_row(row: &[f32], scale: f32, u: Option<&[f64]>) -> Vec<i8> {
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
