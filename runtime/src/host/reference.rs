//! The reference integer arithmetic, written once, plainly, from the TFLM
//! reference kernels, independently of the runtime's code. Tests hold the
//! runtime to it bit for bit.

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
    let shifted =
        (i128::from(x) * (1i128 << left)).clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32;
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
                    acc += i64::from(l.weights[c * l.in_len + i]) * (i64::from(q) - i64::from(zp));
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
