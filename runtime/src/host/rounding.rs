//! GPTQ-style weight rounding: each channel's weights are rounded in turn,
//! each rounding error spread over the weights not yet rounded through the
//! inverse covariance of the layer's calibration inputs.
//!
//! The linear algebra (covariance, Cholesky factors, inverse) is nalgebra's.
//! It replaced a hand-written factorisation whose operation order differed,
//! so the factor `U` differs from the old one in its last bits; rounding
//! decisions are far coarser than that, and no exported byte changed (the
//! golden blob, and 144 default, odd-shaped and on-grid networks compared
//! blob for blob when it was replaced).

use nalgebra::{Cholesky, DMatrix};

/// `E[(x - mean)(x - mean)^T]` of `rows` (each `n` long); zero without rows.
pub(super) fn covariance(rows: &[Vec<f64>], n: usize) -> DMatrix<f64> {
    if rows.is_empty() {
        return DMatrix::zeros(n, n);
    }
    let x = DMatrix::from_fn(rows.len(), n, |r, c| rows[r][c]);
    let mean = x.row_mean();
    let centred = DMatrix::from_fn(rows.len(), n, |r, c| x[(r, c)] - mean[c]);
    centred.tr_mul(&centred) / rows.len() as f64
}

/// The upper Cholesky factor `U` of the inverse of `cov` (dampened by one
/// percent of its mean diagonal so it is positive definite), `cov^-1 = U^T U`:
/// what [`round_row`] walks along. `None` if it still is not.
pub(super) fn inverse_cholesky(cov: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = cov.nrows();
    let damp = 0.01 * (cov.trace() / n.max(1) as f64).max(1e-12);
    let h = cov + DMatrix::identity(n, n) * damp;
    let inv = Cholesky::new(h)?.inverse();
    // nalgebra's factor is lower, inv = L L^T, so U = L^T: row i of U
    // spreads the rounding error of weight i over the weights after it.
    let l = Cholesky::new(inv)?.unpack();
    l.iter().all(|v| v.is_finite()).then(|| l.transpose())
}

/// One channel's int8 weights for the float row `row` at scale `scale`.
///
/// With `u` (from [`inverse_cholesky`] of the input covariance), each weight
/// is rounded in turn and its rounding error is spread over the weights not
/// yet rounded so as to keep the variance of the channel's output error
/// `sum_i (q_i s - w_i) x_i` over the calibration inputs small (Optimal
/// Brain Quantisation as in GPTQ, Frantar et al., 2023). The mean of that
/// error is the bias correction's job. Without `u`, rounding to nearest.
pub(super) fn round_row(row: &[f32], scale: f32, u: Option<&DMatrix<f64>>) -> Vec<i8> {
    let n = row.len();
    let s = f64::from(scale);
    let mut w: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
    let mut q = vec![0i8; n];
    for i in 0..n {
        let qi = (w[i] / s).round().clamp(-127.0, 127.0);
        q[i] = qi as i8;
        if let Some(u) = u {
            let e = (w[i] - qi * s) / u[(i, i)];
            for j in i + 1..n {
                w[j] -= e * u[(i, j)];
            }
        }
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::SplitMix64;

    fn sample_rows(n: usize, count: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = SplitMix64::new(seed);
        (0..count)
            .map(|_| {
                let common = f64::from(rng.range_f32(-1.0, 1.0));
                // Correlated inputs, one of them constant, as calibration data has.
                (0..n)
                    .map(|i| match i {
                        0 => 3.0,
                        _ => common * i as f64 + f64::from(rng.range_f32(-0.5, 0.5)),
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn the_factor_is_of_the_dampened_inverse() {
        let n = 6;
        let cov = covariance(&sample_rows(n, 400, 1), n);
        assert!(
            cov.row(0).iter().all(|&v| v == 0.0),
            "a constant input has no variance"
        );
        let u = inverse_cholesky(&cov).unwrap();
        for i in 0..n {
            for j in 0..i {
                assert_eq!(u[(i, j)], 0.0, "U is upper triangular");
            }
        }
        let damp = 0.01 * cov.trace() / n as f64;
        let h = &cov + DMatrix::identity(n, n) * damp;
        let identity = u.tr_mul(&u) * h;
        assert!((identity - DMatrix::identity(n, n)).amax() < 1e-9);
    }

    #[test]
    fn error_feedback_lowers_the_output_error() {
        let n = 8;
        let rows = sample_rows(n, 500, 2);
        let u = inverse_cholesky(&covariance(&rows, n)).unwrap();
        let mut rng = SplitMix64::new(3);
        let scale = 0.05f32;
        let (mut nearest_err, mut gptq_err) = (0.0, 0.0);
        for _ in 0..20 {
            let w: Vec<f32> = (0..n).map(|_| rng.range_f32(-1.0, 1.0)).collect();
            let variance = |q: &[i8]| {
                let errs: Vec<f64> = rows
                    .iter()
                    .map(|x| {
                        (0..n)
                            .map(|i| (f64::from(q[i]) * f64::from(scale) - f64::from(w[i])) * x[i])
                            .sum::<f64>()
                    })
                    .collect();
                let mean = errs.iter().sum::<f64>() / errs.len() as f64;
                errs.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>()
            };
            let nearest = round_row(&w, scale, None);
            let expected: Vec<i8> = w.iter().map(|v| (v / scale).round() as i8).collect();
            assert_eq!(nearest, expected, "without a factor, rounding to nearest");
            nearest_err += variance(&nearest);
            gptq_err += variance(&round_row(&w, scale, Some(&u)));
        }
        assert!(gptq_err < 0.5 * nearest_err, "{gptq_err} vs {nearest_err}");
    }
}
