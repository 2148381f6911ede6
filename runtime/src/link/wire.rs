//! Conventions shared by the firmware and the simulated vehicle: ids, frames,
//! fixed-point fence coordinates, modes and parameters. `docs/mavlink.md`
//! holds the same facts as tables.

/// The vehicle's system id.
pub const VEHICLE_SYSTEM: u8 = 1;
/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT: u8 = 1;
/// The downward camera's component id (MAV_COMP_ID_CAMERA).
pub const CAMERA_COMPONENT: u8 = 100;
/// The tracking firmware's component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const FIRMWARE_COMPONENT: u8 = 191;

/// SET_POSITION_TARGET_LOCAL_NED type mask: position only (velocity,
/// acceleration, yaw and yaw rate ignored).
pub const POSITION_ONLY_TYPE_MASK: u16 = 0x0DF8;

/// SET_POSITION_TARGET_LOCAL_NED type mask: position with a velocity
/// feed-forward (acceleration, yaw and yaw rate ignored), what the firmware
/// sends.
pub const POSITION_VELOCITY_TYPE_MASK: u16 = 0x0DC0;

/// Force-disarm magic number in COMMAND_LONG param2 of MAV_CMD_COMPONENT_ARM_DISARM.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// World frame (x east, y north, z altitude up) to local NED (x north, y
/// east, z down). The origin is the arena's south-west corner. Swapping and
/// negating are exact in floating point, so both sides see identical bits.
pub fn ned_from_world(p: [f32; 3]) -> [f32; 3] {
    [p[1], p[0], -p[2]]
}

/// Local NED to the world frame; the inverse of [`ned_from_world`].
pub fn world_from_ned(n: [f32; 3]) -> [f32; 3] {
    [n[1], n[0], -n[2]]
}

/// The fence's fixed-point coordinates (MISSION_ITEM_INT x and y), defined
/// once in [`crate::fence_grid`] because the host's perception rounds to the
/// same grid without this link.
pub use crate::fence_grid::{fence_from_m, fence_m, quantize_m, FENCE_UNITS_PER_M};

/// MISSION_ITEM_INT `param2` of a MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
/// (reserved by the command) on a building that moves: the vehicle marks
/// them so for an onboard peer, which then expects each tick's position in
/// the tick's [`MOVES_ARRAY_NAME`] array instead of downloading the fence
/// again.
pub const MOVING_ITEM_PARAM2: f32 = 1.0;

/// DEBUG_FLOAT_ARRAY (#350) `name` of a tick's moving-building positions:
/// `time_usec` is the tick's boot time (the LOCAL_POSITION_NED it goes
/// with, in microseconds), `array_id` the index, among the fence's moving
/// items in fence order, of the first building it holds, and `data` the
/// buildings' centres as (north, east) pairs in metres, each on the fence's
/// grid ([`quantize_m`]), so a float carries the fence's value exactly.
/// TUNNEL (#385) would be MAVLink's message for this, but the `mavlink`
/// crate refuses a TUNNEL whose payload type is not in its registered
/// enum, as any local one is.
pub const MOVES_ARRAY_NAME: &str = "TRK_MOVES";

/// Moving buildings one DEBUG_FLOAT_ARRAY holds: its 58 floats in pairs.
pub const MOVES_PER_ARRAY: usize = 29;

/// Geodetic places around a local frame's origin, as the vehicle reports
/// them (GLOBAL_POSITION_INT, GPS_RAW_INT, HOME_POSITION, a global fence) and
/// the firmware reads them back (a global fence through HOME_POSITION).
///
/// The conversion is a local-tangent (equirectangular) projection about the
/// origin on a sphere of PX4's radius: north = Δlatitude · R, east =
/// Δlongitude · R · cos(latitude₀). It is exact in both directions up to
/// the wire's 10⁻⁷ degree grid: [`Origin::place_e7`] rounds to the nearest
/// grid point (at most 0.56 cm off), and [`Origin::offset_m`] of a grid
/// point is that point's offset exactly as `f64` computes it, so
/// `place_e7(offset_m(p)) == p`. Over the few hundred metres of an arena the
/// projection differs from PX4's azimuthal-equidistant one by well under a
/// millimetre.
pub mod geo {
    /// Earth's radius, metres (PX4's CONSTANTS_RADIUS_OF_EARTH).
    pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

    /// Degrees times 10⁷ per radian.
    const E7_PER_RAD: f64 = 1e7 * 180.0 / core::f64::consts::PI;

    /// A local frame's origin on the Earth, degrees × 10⁷ (MAVLink's int32 lat/lon).
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct Origin {
        /// Latitude, degrees × 10⁷.
        pub lat_e7: i32,
        /// Longitude, degrees × 10⁷.
        pub lon_e7: i32,
    }

    impl Origin {
        fn cos_lat(&self) -> f64 {
            libm::cos(f64::from(self.lat_e7) / E7_PER_RAD)
        }

        /// Where `lat_e7, lon_e7` is from the origin: `[north, east]`, metres.
        pub fn offset_m(&self, lat_e7: i32, lon_e7: i32) -> [f64; 2] {
            let d_lat = (i64::from(lat_e7) - i64::from(self.lat_e7)) as f64;
            let d_lon = (i64::from(lon_e7) - i64::from(self.lon_e7)) as f64;
            [
                d_lat / E7_PER_RAD * EARTH_RADIUS_M,
                d_lon / E7_PER_RAD * EARTH_RADIUS_M * self.cos_lat(),
            ]
        }

        /// The place `north_m, east_m` from the origin: `[lat_e7, lon_e7]`,
        /// rounded to the nearest 10⁻⁷ degree and saturated to the int32
        /// range (a non-finite offset is the origin).
        pub fn place_e7(&self, north_m: f64, east_m: f64) -> [i32; 2] {
            let to_e7 = |base: i32, d_e7: f64| {
                let v = f64::from(base) + libm::round(d_e7);
                if v.is_nan() {
                    base
                } else {
                    v.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
                }
            };
            let cos = self.cos_lat().max(1e-9);
            [
                to_e7(self.lat_e7, north_m / EARTH_RADIUS_M * E7_PER_RAD),
                to_e7(self.lon_e7, east_m / (EARTH_RADIUS_M * cos) * E7_PER_RAD),
            ]
        }
    }
}

/// PX4's custom-mode encoding (main mode in bits 16..24, sub mode in 24..32),
/// so ground stations name the vehicle's modes.
pub mod px4 {
    /// PX4 main mode AUTO.
    pub const MAIN_AUTO: u8 = 4;
    /// PX4 main mode OFFBOARD.
    pub const MAIN_OFFBOARD: u8 = 6;
    /// AUTO sub mode TAKEOFF.
    pub const SUB_AUTO_TAKEOFF: u8 = 2;
    /// AUTO sub mode LOITER (PX4's "Hold").
    pub const SUB_AUTO_LOITER: u8 = 3;
    /// AUTO sub mode RTL (return to launch).
    pub const SUB_AUTO_RTL: u8 = 5;
    /// AUTO sub mode LAND.
    pub const SUB_AUTO_LAND: u8 = 6;

    /// The HEARTBEAT custom_mode of `main`.`sub`.
    pub const fn custom_mode(main: u8, sub: u8) -> u32 {
        ((main as u32) << 16) | ((sub as u32) << 24)
    }

    /// The main mode of a HEARTBEAT custom_mode.
    pub const fn main_mode(custom_mode: u32) -> u8 {
        (custom_mode >> 16) as u8
    }
}

/// ArduCopter's flight modes (HEARTBEAT custom_mode is the mode number).
pub mod ardupilot {
    /// GUIDED: the mode that flies SET_POSITION_TARGET_LOCAL_NED, ArduPilot's
    /// offboard.
    pub const COPTER_GUIDED: u32 = 4;
}

/// The vehicle parameters the firmware reads before flying: the world's
/// motion and camera rules, published as REAL32 parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Param {
    /// One horizontal move, metres.
    StepM = 0,
    /// Lowest flight altitude, metres.
    HMinM = 1,
    /// Highest flight altitude, metres.
    HMaxM = 2,
    /// Number of height levels.
    NLevels = 3,
    /// Camera half-angle, radians.
    FovRad = 4,
    /// How far outside the arena the vehicle may fly, metres.
    MarginM = 5,
    /// 1 when the `hold` move is available.
    Hold = 6,
    /// One world tick, milliseconds of vehicle time.
    TickMs = 7,
    /// 1 when every tick's LOCAL_POSITION_NED comes with the camera's
    /// LANDING_TARGET (`position_valid` 0 when the target is not seen) and a
    /// [`FENCE_VALUE_NAME`] NAMED_VALUE_INT, all stamped with the tick: the
    /// firmware then decides a tick only once all three have arrived, so a
    /// lost report is waited for (lockstep sends the tick again), never
    /// guessed.
    TickReports = 8,
}

impl Param {
    /// Every parameter, in index order.
    pub const ALL: [Param; 9] = [
        Param::StepM,
        Param::HMinM,
        Param::HMaxM,
        Param::NLevels,
        Param::FovRad,
        Param::MarginM,
        Param::Hold,
        Param::TickMs,
        Param::TickReports,
    ];

    /// Number of parameters.
    pub const COUNT: usize = Param::ALL.len();

    /// The parameter id on the wire (at most 16 characters).
    pub const fn name(self) -> &'static str {
        match self {
            Param::StepM => "TRK_STEP_M",
            Param::HMinM => "TRK_HMIN_M",
            Param::HMaxM => "TRK_HMAX_M",
            Param::NLevels => "TRK_NLEVELS",
            Param::FovRad => "TRK_FOV_RAD",
            Param::MarginM => "TRK_MARGIN_M",
            Param::Hold => "TRK_HOLD",
            Param::TickMs => "TRK_TICK_MS",
            Param::TickReports => "TRK_TICK_RPT",
        }
    }

    /// Whether `v` is a value this parameter can take: finite and inside
    /// what any vehicle the runtime flies could have (a NaN, or a move of
    /// 1e30 m, is a broken autopilot, not a vehicle).
    pub fn accepts(self, v: f32) -> bool {
        let flag = v == 0.0 || v == 1.0;
        v.is_finite()
            && match self {
                Param::StepM => v > 0.0 && v <= 1000.0,
                Param::HMinM | Param::HMaxM => v.abs() <= 10_000.0,
                Param::NLevels => (1.0..=1000.0).contains(&v) && libm::truncf(v) == v,
                Param::FovRad => v > 0.0 && v < core::f32::consts::FRAC_PI_2,
                Param::MarginM => (0.0..=10_000.0).contains(&v),
                Param::Hold | Param::TickReports => flag,
                Param::TickMs => (1.0..=60_000.0).contains(&v),
            }
    }

    /// The parameter whose id is `id` (the NUL-trimmed bytes of PARAM_VALUE.param_id).
    pub fn from_name(id: &[u8]) -> Option<Param> {
        Param::ALL
            .iter()
            .copied()
            .find(|p| p.name().as_bytes() == id)
    }

    /// Its index in [`Param::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// DEBUG_FLOAT_ARRAY (#350) `name` of the firmware's shield report, sent
/// with each decision: `time_usec` is the tick's boot time (the tick it
/// answers, in microseconds), `array_id` 0, and `data` this flight's
/// `base::ShieldCounters` in their `to_array` order. A count is a float,
/// exact below 2^24 ([`SHIELD_COUNT_MAX`], where it saturates: a flight of
/// 19 days at 10 Hz). One message carries what five NAMED_VALUE_INTs did.
pub const SHIELD_ARRAY_NAME: &str = "TRK_SHIELD";

/// Largest shield count a report carries exactly (2^24, a float's integers).
pub const SHIELD_COUNT_MAX: u32 = 1 << 24;

/// NAMED_VALUE_INT name under which the vehicle stamps each tick with the
/// fence id in force (see [`Param::TickReports`]).
pub const FENCE_VALUE_NAME: &str = "TRK_FENCE";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geodetic_places_round_trip_both_ways() {
        // PX4 SITL's default home, Zurich.
        let o = geo::Origin {
            lat_e7: 473_977_420,
            lon_e7: 85_455_940,
        };
        assert_eq!(o.offset_m(o.lat_e7, o.lon_e7), [0.0, 0.0]);
        assert_eq!(o.place_e7(0.0, 0.0), [o.lat_e7, o.lon_e7]);
        // 10^-7 degrees of latitude is 1.113 cm everywhere.
        let [n, e] = o.offset_m(o.lat_e7 + 1, o.lon_e7);
        assert!((n - 0.011_131_95).abs() < 1e-8 && e == 0.0, "{n} {e}");
        for (north, east) in [
            (0.0, 0.0),
            (100.0, 0.0),
            (0.0, 100.0),
            (-37.25, 412.5),
            (1e4, -1e4),
        ] {
            let [lat, lon] = o.place_e7(north, east);
            let [n, e] = o.offset_m(lat, lon);
            // Within half a grid step of the place asked for...
            assert!(
                (n - north).abs() <= 0.0056 && (e - east).abs() <= 0.0056,
                "{north} {east}: {n} {e}"
            );
            // ...and a grid point comes back as itself.
            assert_eq!(o.place_e7(n, e), [lat, lon]);
        }
        assert_eq!(o.place_e7(f64::NAN, f64::INFINITY), [o.lat_e7, i32::MAX]);
    }

    #[test]
    fn ned_mapping_is_an_exact_involution() {
        let p = [12.5f32, -3.25, 40.0];
        assert_eq!(ned_from_world(p), [-3.25, 12.5, -40.0]);
        assert_eq!(world_from_ned(ned_from_world(p)), p);
    }

    #[test]
    fn param_names_fit_and_round_trip() {
        for p in Param::ALL {
            assert!(p.name().len() <= 16);
            assert_eq!(Param::from_name(p.name().as_bytes()), Some(p));
            assert_eq!(Param::ALL[p.index()], p);
        }
        assert_eq!(Param::from_name(b"TRK"), None);
        assert!(SHIELD_ARRAY_NAME.len() <= 10);
        assert!(MOVES_ARRAY_NAME.len() <= 10);
        assert_eq!(SHIELD_COUNT_MAX as f32 as u32, SHIELD_COUNT_MAX);
        assert!(FENCE_VALUE_NAME.len() <= 10);
        assert_eq!(px4::main_mode(px4::custom_mode(px4::MAIN_OFFBOARD, 0)), 6);
    }
}
