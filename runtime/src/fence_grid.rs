//! The 0.1 mm grid obstacle centres live on: the fence's fixed-point
//! coordinates (MISSION_ITEM_INT x and y carry local metres times 10^4 in an
//! int32; `link::wire` re-exports these for the MAVLink link).
//!
//! Defined here, outside the `mavlink` feature, because the host's
//! perception (`tfdqn-perception`) rounds every obstacle to the same grid:
//! `tfdqn eval` and `tfdqn sitl run` then feed the runtime the same bits on
//! every layout, random ones included.

/// MISSION_ITEM_INT carries local x and y as metres times 10^4 in an int32.
pub const FENCE_UNITS_PER_M: f64 = 1e4;

/// A local coordinate, metres, as MISSION_ITEM_INT's x or y: rounded to
/// 0.1 mm and saturated to the int32 range (NaN becomes 0).
pub fn fence_from_m(m: f64) -> i32 {
    let units = libm::round(m * FENCE_UNITS_PER_M);
    if units.is_nan() {
        0
    } else {
        units.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}

/// MISSION_ITEM_INT's x or y back to metres, as the runtime's `f32`.
///
/// `fence_m(fence_from_m(v))` equals `quantize_m(v)` bit for bit, so a
/// simulator that quantises its map with [`quantize_m`] shows the policy
/// exactly the map the firmware downloads.
pub fn fence_m(units: i32) -> f32 {
    (f64::from(units) / FENCE_UNITS_PER_M) as f32
}

/// A coordinate, metres, rounded to the fence's 0.1 mm grid, as `f32`.
/// Multiples of 0.5 m (every fixed layout we ship) pass through unchanged.
pub fn quantize_m(m: f64) -> f32 {
    fence_m(fence_from_m(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fence_coordinates() {
        assert_eq!(fence_from_m(75.5), 755_000);
        assert_eq!(fence_m(755_000), 75.5);
        assert_eq!(fence_from_m(f64::NAN), 0);
        assert_eq!(fence_from_m(1e12), i32::MAX);
        for half_m in -400..=400 {
            let v = f64::from(half_m) * 0.5;
            assert_eq!(quantize_m(v), v as f32, "{v}");
        }
        assert_eq!(quantize_m(37.123_456_789), 37.1235);
    }
}
