//! Fixed-point arithmetic of the TFLM / CMSIS-NN int8 scheme.
//!
//! A real multiplier `m = s_in * s_w / s_out` is stored as a Q31 integer
//! `M` in `[2^30, 2^31)` and a power-of-two `shift`, `m = M / 2^31 * 2^shift`.
//! Requantising an int32 accumulator is then gemmlowp's two-step rounding:
//! a saturating rounding doubling high multiply, then a rounding divide by a
//! power of two. These functions are the runtime's; `crate::host::reference`
//! holds an independent host-side version the tests compare bit for bit.

/// Smallest shift a blob may carry (a right shift by 31).
pub const MIN_SHIFT: i8 = -31;

/// Largest shift a blob may carry (a left shift by 30), as in TFLM.
pub const MAX_SHIFT: i8 = 30;

/// Smallest non-zero Q31 multiplier: `frexp` mantissas are at least one half.
pub const MIN_MULTIPLIER: i32 = 1 << 30;

/// Whether `(multiplier, shift)` is a well-formed requantisation pair.
pub fn requant_params_valid(multiplier: i32, shift: i8) -> bool {
    (multiplier == 0 || multiplier >= MIN_MULTIPLIER) && (MIN_SHIFT..=MAX_SHIFT).contains(&shift)
}

/// `round(a * b / 2^31)`, saturating the one overflowing case `MIN * MIN`.
///
/// This is gemmlowp's `SaturatingRoundingDoublingHighMul`: add a nudge of
/// one half (one half less one unit for negative products), then divide
/// truncating towards zero. For a negative product `p`, truncating
/// `(p + 1 - 2^30) / 2^31` towards zero is flooring `(p + 2^30) / 2^31`, so
/// both signs are one add and one arithmetic shift: rounding half up. Only
/// `MIN * MIN = 2^62` leaves the i32 range, and only upwards.
#[inline]
pub fn saturating_rounding_doubling_high_mul(a: i32, b: i32) -> i32 {
    let ab = i64::from(a) * i64::from(b);
    // |ab| <= 2^62, so the add cannot overflow.
    ((ab + (1 << 30)) >> 31).min(i64::from(i32::MAX)) as i32
}

/// `x / 2^exponent`, rounding half away from zero (gemmlowp's `RoundingDivideByPOT`).
///
/// `exponent` is in `0..=31`; larger values are clamped to 31. gemmlowp
/// adds one to the truncated quotient when the remainder exceeds
/// `mask / 2` (`mask / 2 + 1` below zero); adding `(mask + [x >= 0]) / 2`
/// before the arithmetic shift is the same in one step.
#[inline]
pub fn rounding_divide_by_pot(x: i32, exponent: u32) -> i32 {
    let exponent = exponent.min(31);
    let mask: i64 = (1i64 << exponent) - 1;
    let nudge = (mask + i64::from(x >= 0)) >> 1;
    // |x| + nudge < 2^32: no overflow in i64, and the quotient fits i32.
    ((i64::from(x) + nudge) >> exponent) as i32
}

/// `x * M / 2^31 * 2^shift`, the TFLM `MultiplyByQuantizedMultiplier`.
///
/// A left shift that would overflow saturates (TFLM leaves that case
/// undefined; no blob the builder makes reaches it).
#[inline]
pub fn multiply_by_quantized_multiplier(x: i32, multiplier: i32, shift: i8) -> i32 {
    // Exactly one of the two shifts is non-zero, so each side skips the
    // other's work; the builder's multipliers are all below one (`shift <= 0`).
    if shift > 0 {
        let shifted =
            (i64::from(x) << shift.min(31)).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        saturating_rounding_doubling_high_mul(shifted, multiplier)
    } else {
        rounding_divide_by_pot(
            saturating_rounding_doubling_high_mul(x, multiplier),
            shift.unsigned_abs().into(),
        )
    }
}

/// [`multiply_by_quantized_multiplier`] for the pairs a loaded blob holds
/// ([`requant_params_valid`]), in one pass of i64 arithmetic: the
/// runtime's per-channel hot path.
///
/// With a multiplier in `0..2^31` the high multiply cannot saturate
/// (only `MIN * MIN` does), so its result stays in i64 and goes straight
/// into the rounding shift. For every valid pair the result is
/// [`multiply_by_quantized_multiplier`]'s bit for bit (a unit test sweeps
/// them); an invalid pair gives some value, never a panic.
#[inline(always)]
pub fn requantize(x: i32, multiplier: i32, shift: i8) -> i32 {
    if shift > 0 {
        return requantize_left(x, multiplier, shift);
    }
    // Valid shifts are at least -31, so the mask changes nothing for them.
    let right = u32::from(shift.unsigned_abs()) & 31;
    // With a multiplier below 2^31, `|x M / 2^31| < |x|`: the rounded high
    // half fits i32 (an invalid pair wraps here, and gives some value).
    let high = ((i64::from(x) * i64::from(multiplier) + (1 << 30)) >> 31) as i32;
    // Rounding half away from zero, as `multiply_by_quantized_multiplier`'s
    // `RoundingDivideByPOT`, in i32 without its overflow: one below zero
    // turns the ties down, then half up is one more shift. `high` is within
    // `i32::MAX - 1`, so the `+ 1` cannot overflow for a valid pair
    // (wrapping keeps an invalid one from panicking).
    if right == 0 {
        return high;
    }
    let lowered = high + (high >> 31);
    (lowered >> (right - 1)).wrapping_add(1) >> 1
}

/// [`requantize`] for a right shift (`shift` in `-31..=-1`), bit for bit,
/// with no test of the shift: `right - 1` is `!shift`. A layer whose
/// shifts are all right shifts (checked once, at load) takes it for every
/// channel; other shifts give some value, never a panic.
#[inline(always)]
pub fn requantize_right(x: i32, multiplier: i32, shift: i8) -> i32 {
    let high = ((i64::from(x) * i64::from(multiplier) + (1 << 30)) >> 31) as i32;
    let lowered = high.wrapping_add(high >> 31);
    lowered
        .wrapping_shr(u32::from((!shift).cast_unsigned()))
        .wrapping_add(1)
        >> 1
}

/// [`requantize_right`] for `|x| < 2^30`, bit for bit: the rounded high
/// half `(x M + 2^30) >> 31` is `(2x M + 2^31) >> 32`, the rounded high
/// word of `2x` times `M`, which the Cortex-M4F's `SMMULR` gives in one
/// instruction (elsewhere the same sum in `i64`). A layer whose sums stay
/// below `2^30` (its biases checked once, at load) takes it; for a larger
/// `x` it gives some value, never a panic.
#[inline(always)]
pub fn requantize_right_small(x: i32, multiplier: i32, shift: i8) -> i32 {
    let high = rounded_high_word(x.wrapping_shl(1), multiplier);
    let lowered = high.wrapping_add(high >> 31);
    lowered
        .wrapping_shr(u32::from((!shift).cast_unsigned()))
        .wrapping_add(1)
        >> 1
}

/// `(a b + 2^31) >> 32`: `SMMULR` on the Cortex-M4F.
#[cfg(tfdqn_arm_dsp)]
#[inline(always)]
#[allow(unsafe_code, reason = "SMMULR has no stable intrinsic")]
fn rounded_high_word(a: i32, b: i32) -> i32 {
    let high;
    // SAFETY: one register-only instruction: no memory, no stack, no flags.
    unsafe {
        core::arch::asm!(
            "smmulr {h}, {a}, {b}",
            h = out(reg) high,
            a = in(reg) a,
            b = in(reg) b,
            options(pure, nomem, nostack, preserves_flags),
        );
    }
    high
}

/// `(a b + 2^31) >> 32`, in `i64`.
#[cfg(not(tfdqn_arm_dsp))]
#[inline(always)]
fn rounded_high_word(a: i32, b: i32) -> i32 {
    ((i64::from(a) * i64::from(b) + (1 << 31)) >> 32) as i32
}

/// The left-shift side of [`requantize`] (multipliers of one and more),
/// which the builder never writes: kept out of the hot loop.
#[cold]
#[inline(never)]
fn requantize_left(x: i32, multiplier: i32, shift: i8) -> i32 {
    multiply_by_quantized_multiplier(x, multiplier, shift)
}

/// Quantises one real value to int8 with `scale` and `zero_point`:
/// `clamp(round(x / scale) + zp, -128, 127)`, rounding half away from zero.
///
/// A NaN quantises to the zero point (real 0), so a broken input cannot turn
/// into an extreme activation.
#[inline]
pub fn quantize_f32(x: f32, scale: f32, zero_point: i8) -> i8 {
    let (v, zp) = (x / scale, i32::from(zero_point));
    // Within +-512, the magic add's value takes a plain add.
    #[cfg(not(target_arch = "arm"))]
    let q = round_by_magic(v) + zp;
    #[cfg(target_arch = "arm")]
    let q = round_by_conversion(v).saturating_add(zp);
    q.clamp(-128, 127) as i8
}

/// `roundf(v)` for `|v|` up to 512 (beyond, 512 of `v`'s sign; NaN:
/// 0), by the magic add, on x86-64: no libm
/// call, no branch and no float-to-int conversion (each was a large part
/// of a decision's instructions), so the loop over features vectorises.
/// Its twin, [`round_by_conversion`], gives the same quantised values (a
/// unit test compares them); each is slow on the other's target.
#[cfg_attr(target_arch = "arm", allow(dead_code))]
#[inline(always)]
fn round_by_magic(v: f32) -> i32 {
    /// `1.5 * 2^23`: adding it leaves `v` rounded to an integer (to nearest,
    /// ties to even) in the low mantissa bits, for `|v| < 2^22`.
    const MAGIC: f32 = 12_582_912.0;
    // NaN becomes real 0 by a select, the value is clamped (beyond +-512 it
    // saturates either way), rounded by the magic add, and read back from
    // the bits.
    let v = if v.is_nan() {
        0.0
    } else {
        v.clamp(-512.0, 512.0)
    };
    let y = v + MAGIC;
    // Both bit patterns are below 2^31, so the casts keep their values.
    let nearest_even = y.to_bits() as i32 - MAGIC.to_bits() as i32;
    // Exact: `v` and `y - MAGIC` are within one half of each other. A tie
    // that went to the even integer towards zero moves one step away from
    // zero, which makes this `roundf`, bit for bit.
    let d = v - (y - MAGIC);
    nearest_even + i32::from(d >= 0.5 && v > 0.0) - i32::from(d <= -0.5 && v < 0.0)
}

/// `roundf(v)` saturated to the i32 range (NaN: 0), on the Cortex-M4F:
/// each `as i32` is one VCVT, whose semantics Rust's saturating cast has
/// (towards zero, saturating, NaN to 0), where the magic add's compares
/// cost a VMRS each.
#[cfg_attr(not(target_arch = "arm"), allow(dead_code))]
#[inline(always)]
fn round_by_conversion(v: f32) -> i32 {
    let truncated = v as i32;
    // Exact: below 2^23 `v` and its truncation share an exponent (or the
    // truncation is 0); from 2^23 to 2^31 `v` is an integer and `d` is 0;
    // beyond, `truncated` has saturated and `d` has `v`'s sign.
    let d = v - truncated as f32;
    // `2d` is exact too: 1 where the dropped fraction is at least a half,
    // -1 where it is at most minus a half, else 0 (NaN: 0): ties away from
    // zero, as `roundf`.
    truncated.saturating_add((d + d) as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srdhm_known_values() {
        assert_eq!(
            saturating_rounding_doubling_high_mul(i32::MIN, i32::MIN),
            i32::MAX
        );
        // 0.5 * 0.5 in Q31 is 0.25.
        assert_eq!(
            saturating_rounding_doubling_high_mul(1 << 30, 1 << 30),
            1 << 29
        );
        // 3 * 0.5 = 1.5 rounds up to 2; gemmlowp's negative nudge is one
        // short of a half, so -1.5 rounds towards zero, to -1. TFLM and
        // CMSIS-NN share this asymmetry, and bit-exactness means keeping it.
        assert_eq!(saturating_rounding_doubling_high_mul(3, 1 << 30), 2);
        assert_eq!(saturating_rounding_doubling_high_mul(-3, 1 << 30), -1);
        assert_eq!(saturating_rounding_doubling_high_mul(-5, 1 << 30), -2);
        assert_eq!(saturating_rounding_doubling_high_mul(0, i32::MAX), 0);
    }

    #[test]
    fn rdbp_known_values() {
        assert_eq!(rounding_divide_by_pot(5, 1), 3);
        assert_eq!(rounding_divide_by_pot(-5, 1), -3);
        assert_eq!(rounding_divide_by_pot(4, 1), 2);
        assert_eq!(rounding_divide_by_pot(7, 2), 2);
        assert_eq!(rounding_divide_by_pot(-7, 2), -2);
        assert_eq!(rounding_divide_by_pot(i32::MIN, 31), -1);
        assert_eq!(rounding_divide_by_pot(i32::MAX, 31), 1);
        assert_eq!(rounding_divide_by_pot(123, 0), 123);
        assert_eq!(rounding_divide_by_pot(-1, 40), 0);
    }

    #[test]
    fn mbqm_known_values() {
        // 0.75 = 0.75 * 2^0: 100 * 0.75 = 75.
        let m = (0.75f64 * 2f64.powi(31)) as i32;
        assert_eq!(multiply_by_quantized_multiplier(100, m, 0), 75);
        // 0.75 * 2^-3 = 0.09375: 100 -> 9.375 -> 9.
        assert_eq!(multiply_by_quantized_multiplier(100, m, -3), 9);
        // 0.75 * 2^2 = 3.
        assert_eq!(multiply_by_quantized_multiplier(100, m, 2), 300);
        // Left-shift overflow saturates instead of wrapping; then
        // (2^31 - 1)^2 / 2^31 is just above 2^31 - 2.
        assert_eq!(
            multiply_by_quantized_multiplier(i32::MAX, i32::MAX, 30),
            i32::MAX - 1
        );
        assert_eq!(
            multiply_by_quantized_multiplier(i32::MIN, i32::MAX, 30),
            i32::MIN + 1
        );
    }

    #[test]
    fn requantize_is_mbqm_for_valid_pairs() {
        let mut rng = base::SplitMix64::new(0x5eed);
        let mut next = move || rng.next_u64();
        let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX - 1, i32::MAX];
        let mults = [0, MIN_MULTIPLIER, MIN_MULTIPLIER + 1, i32::MAX];
        for shift in MIN_SHIFT..=MAX_SHIFT {
            for &x in &edges {
                for &m in &mults {
                    assert_eq!(
                        requantize(x, m, shift),
                        multiply_by_quantized_multiplier(x, m, shift),
                        "{x} {m} {shift}"
                    );
                }
            }
            for _ in 0..20_000 {
                let r = next();
                let m = MIN_MULTIPLIER + (r as i32 & (MIN_MULTIPLIER - 1));
                // Small accumulators, as layers make, and any i32.
                let x = if r >> 63 == 0 {
                    (r >> 32) as i32 >> 8
                } else {
                    (r >> 32) as i32
                };
                assert_eq!(
                    requantize(x, m, shift),
                    multiply_by_quantized_multiplier(x, m, shift),
                    "{x} {m} {shift}"
                );
            }
        }
    }

    #[test]
    fn the_right_shift_paths_are_requantize() {
        let mut rng = base::SplitMix64::new(0x51de);
        let mut next = move || rng.next_u64();
        let small = 1 << 30;
        let edges = [-small + 1, -small / 2, -1, 0, 1, small / 2, small - 1];
        let mults = [0, MIN_MULTIPLIER, MIN_MULTIPLIER + 1, i32::MAX];
        for shift in MIN_SHIFT..=-1 {
            let check = |x: i32, m: i32| {
                let want = requantize(x, m, shift);
                assert_eq!(requantize_right(x, m, shift), want, "{x} {m} {shift}");
                if x.unsigned_abs() < 1 << 30 {
                    assert_eq!(requantize_right_small(x, m, shift), want, "{x} {m} {shift}");
                }
            };
            for &x in edges.iter().chain(&[i32::MIN, i32::MAX]) {
                for &m in &mults {
                    check(x, m);
                }
            }
            for _ in 0..20_000 {
                let r = next();
                let m = MIN_MULTIPLIER + (r as i32 & (MIN_MULTIPLIER - 1));
                check((r >> 32) as i32 >> (r & 7), m);
            }
        }
    }

    #[test]
    fn quantize_saturates_and_rounds() {
        assert_eq!(quantize_f32(0.0, 0.1, -5), -5);
        assert_eq!(quantize_f32(0.25, 0.1, 0), 3);
        assert_eq!(quantize_f32(-0.25, 0.1, 0), -3);
        assert_eq!(quantize_f32(1e9, 0.1, 0), 127);
        assert_eq!(quantize_f32(-1e9, 0.1, 0), -128);
        assert_eq!(quantize_f32(f32::NAN, 0.1, 7), 7);
        assert_eq!(quantize_f32(f32::INFINITY, 0.1, 7), 127);
        // Halves round away from zero, as `roundf` does.
        assert_eq!(quantize_f32(2.5, 1.0, 0), 3);
        assert_eq!(quantize_f32(-2.5, 1.0, 0), -3);
        assert_eq!(quantize_f32(0.49999997, 1.0, 0), 0);
        for (v, want) in [
            (0.5, 1),
            (1.5, 2),
            (-0.5, -1),
            (-1.5, -2),
            (-3.5, -4),
            (126.5, 127),
            (-127.5, -128),
            (-0.49999997, 0),
            (1e-30, 0),
            (-1e-30, 0),
        ] {
            assert_eq!(quantize_f32(v, 1.0, 0), want, "{v}");
        }
        // Every half step over the whole unsaturated range, with a zero point.
        for i in -1100..=1100 {
            let v = i as f32 * 0.5;
            let want = (libm::roundf(v) - 3.0).clamp(-128.0, 127.0) as i8;
            assert_eq!(quantize_f32(v, 1.0, -3), want, "{v}");
        }
        for i in -100_000..100_000 {
            let x = i as f32 * 0.000_731;
            let want = (libm::roundf(x / 0.01) + 5.0).clamp(-128.0, 127.0) as i8;
            assert_eq!(quantize_f32(x, 0.01, 5), want, "{x}");
        }
    }

    /// Any bit pattern, and the values next to each half and to the ends
    /// of the i32 range: `roundf`, clamped, NaN to the zero point.
    #[test]
    fn quantize_is_roundf_everywhere() {
        let want = |v: f32, zp: i8| {
            if v.is_nan() {
                zp
            } else {
                (libm::roundf(v) + f32::from(zp)).clamp(-128.0, 127.0) as i8
            }
        };
        // Both spellings, whichever this target flies.
        let twins = |v: f32, zp: i8| {
            let zp = i32::from(zp);
            let q = |r: i32| r.saturating_add(zp).clamp(-128, 127) as i8;
            (q(round_by_magic(v)), q(round_by_conversion(v)))
        };
        let mut rng = base::SplitMix64::new(0xf10a7);
        for _ in 0..2_000_000 {
            let r = rng.next_u64();
            let v = f32::from_bits(r as u32);
            let zp = (r >> 32) as i8;
            assert_eq!(quantize_f32(v, 1.0, zp), want(v, zp), "{v:e} {zp}");
            assert_eq!(twins(v, zp), (want(v, zp), want(v, zp)), "{v:e} {zp}");
        }
        let edges = [
            0.5f32,
            1.5,
            127.5,
            128.5,
            8_388_607.5,
            2_147_483_648.0,
            3e9,
            f32::MAX,
        ];
        for e in edges {
            for v in [e.next_down(), e, e.next_up()] {
                for v in [v, -v] {
                    for zp in [-128, -1, 0, 1, 127] {
                        assert_eq!(quantize_f32(v, 1.0, zp), want(v, zp), "{v:e} {zp}");
                        assert_eq!(twins(v, zp), (want(v, zp), want(v, zp)), "{v:e} {zp}");
                    }
                }
            }
        }
        for v in [f32::INFINITY, f32::NEG_INFINITY, f32::MIN_POSITIVE, -0.0] {
            assert_eq!(quantize_f32(v, 1.0, 3), want(v, 3), "{v:e}");
            assert_eq!(twins(v, 3), (want(v, 3), want(v, 3)), "{v:e}");
        }
    }

    #[test]
    fn param_ranges() {
        assert!(requant_params_valid(0, 0));
        assert!(requant_params_valid(MIN_MULTIPLIER, MIN_SHIFT));
        assert!(requant_params_valid(i32::MAX, MAX_SHIFT));
        assert!(!requant_params_valid(MIN_MULTIPLIER - 1, 0));
        assert!(!requant_params_valid(-5, 0));
        assert!(!requant_params_valid(MIN_MULTIPLIER, 31));
        assert!(!requant_params_valid(MIN_MULTIPLIER, -32));
    }
}
