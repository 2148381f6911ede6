//! The autopilot's telemetry, one builder per MAVLink message: what a
//! healthy PX4 multicopter reports, built from the vehicle's state and its
//! world, with no side effects. Which of them go to whom and when is
//! [`super::streams`]'s business.

use runtime::link::mavlink::dialects::common::{
    GpsFixType, LandingTargetType, MavAutopilot, MavBool, MavFrame, MavLandedState, MavModeFlag,
    MavState, MavSysStatusSensor, MavSysStatusSensorExtended, MavType, MavVtolState, MissionState,
    ATTITUDE_DATA, EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LANDING_TARGET_DATA, LOCAL_POSITION_NED_DATA,
    MISSION_CURRENT_DATA, SYSTEM_TIME_DATA, SYS_STATUS_DATA,
};
use runtime::link::wire;

use super::{Mode, Vehicle};

/// Armed milliseconds per percent of the simulated battery: a pack that
/// would last 50 minutes.
pub(super) const BATTERY_MS_PER_PERCENT: u64 = 30_000;

/// The simulated battery's floor, percent (PX4 SITL's SIM_BAT_MIN_PCT default).
pub(super) const BATTERY_MIN_PERCENT: i8 = 50;

impl Vehicle {
    /// HEARTBEAT (#0): PX4's custom mode, the armed and guided or auto
    /// flags, and the system state (power off once every episode is flown).
    pub(super) fn heartbeat(&self) -> HEARTBEAT_DATA {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        if self.mode == Mode::Offboard {
            base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        } else {
            base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
        }
        let system_status = if self.finished {
            MavState::MAV_STATE_POWEROFF
        } else if self.armed && self.failsafe {
            // MAVLink's "non-normal flight mode (failsafe)".
            MavState::MAV_STATE_CRITICAL
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status,
            mavlink_version: 3,
        }
    }

    /// SYS_STATUS (#1).
    pub(super) fn sys_status(&self) -> SYS_STATUS_DATA {
        // What a healthy PX4 multicopter reports, with the geofence on and
        // the pre-arm checks passing (MAVSDK's "armable") until power off.
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE
            | MavSysStatusSensor::MAV_SYS_STATUS_AHRS
            | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
        let mut health = sensors;
        if self.finished {
            health.remove(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
        }
        SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: health,
            load: 0,
            voltage_battery: self.battery_mv(),
            current_battery: -1,
            drop_rate_comm: 0,
            errors_comm: u16::try_from(self.counters.rx.crc_errors).unwrap_or(u16::MAX),
            errors_count1: 0,
            errors_count2: 0,
            errors_count3: 0,
            errors_count4: 0,
            battery_remaining: self.battery_percent(),
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
        }
    }

    /// The simulated battery's charge, percent: full at boot, 1 % less for
    /// every [`BATTERY_MS_PER_PERCENT`] armed, and never below
    /// [`BATTERY_MIN_PERCENT`], as PX4 SITL's battery simulation
    /// (SIM_BAT_MIN_PCT) holds its charge there, so that a long session
    /// never trips a low-battery failsafe the world has no model of.
    pub(super) fn battery_percent(&self) -> i8 {
        let used = self.armed_ms / BATTERY_MS_PER_PERCENT;
        100i8
            .saturating_sub(i8::try_from(used).unwrap_or(i8::MAX))
            .max(BATTERY_MIN_PERCENT)
    }

    /// The battery's voltage, millivolts: a 4S pack, 14.0 V empty and
    /// 16.8 V full, in proportion to the charge.
    fn battery_mv(&self) -> u16 {
        14_000 + 28 * u16::try_from(self.battery_percent()).unwrap_or(0)
    }

    /// MISSION_CURRENT (#42): the uploaded mission (never started: the
    /// vehicle does not fly AUTO.MISSION), and the fence's id in force.
    pub(super) fn mission_current(&self) -> MISSION_CURRENT_DATA {
        let total = u16::try_from(self.missions.mission.len()).unwrap_or(u16::MAX);
        MISSION_CURRENT_DATA {
            seq: 0,
            total,
            mission_state: if total == 0 {
                MissionState::MISSION_STATE_NO_MISSION
            } else {
                MissionState::MISSION_STATE_NOT_STARTED
            },
            mission_mode: 0,
            mission_id: self.missions.mission_id,
            fence_id: self.fence.id,
            rally_points_id: 0,
        }
    }

    /// Where the autopilot believes it is (a multicopter's estimate), less
    /// how far below the world it is on the ground ([`super::ground`]).
    pub(super) fn position_ned(&self) -> [f32; 3] {
        let p = self.reported();
        wire::ned_from_world([p.x as f32, p.y as f32, p.z as f32])
    }

    /// The world's estimate of the vehicle's position, less how far below
    /// the world it is on the ground ([`super::ground`]).
    fn reported(&self) -> nalgebra::Vector3<f64> {
        let mut p = self.world.estimate();
        p.z -= self.below_world_m();
        p
    }

    /// LOCAL_POSITION_NED (#32): the estimate and the velocity, stamped
    /// with the vehicle's time (in lockstep, the tick to answer).
    pub(super) fn local_position(&self) -> LOCAL_POSITION_NED_DATA {
        let ned = self.position_ned();
        LOCAL_POSITION_NED_DATA {
            time_boot_ms: self.time_ms,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            vx: self.velocity_ned[0],
            vy: self.velocity_ned[1],
            vz: self.velocity_ned[2],
        }
    }

    /// The vehicle's place: latitude and longitude (degE7), altitude above
    /// mean sea level and above home (mm).
    fn global(&self) -> ([i32; 2], i32, i32) {
        let p = self.reported();
        let ll = self.origin.place_e7(p.y, p.x);
        let mm = |m: f64| (m * 1000.0).round().clamp(-2.0e9, 2.0e9) as i32;
        (ll, mm(self.cfg.origin.alt_m + p.z), mm(p.z))
    }

    /// GLOBAL_POSITION_INT (#33).
    pub(super) fn global_position(&self) -> GLOBAL_POSITION_INT_DATA {
        let ([lat, lon], alt, relative_alt) = self.global();
        let cm_s = |v: f32| (v * 100.0).round().clamp(-32767.0, 32767.0) as i16;
        GLOBAL_POSITION_INT_DATA {
            time_boot_ms: self.time_ms,
            lat,
            lon,
            alt,
            relative_alt,
            vx: cm_s(self.velocity_ned[0]),
            vy: cm_s(self.velocity_ned[1]),
            vz: cm_s(self.velocity_ned[2]),
            // Heading unknown: the discrete vehicle has no yaw.
            hdg: u16::MAX,
        }
    }

    /// GPS_RAW_INT (#24): a 3D fix where the estimate is, and the course
    /// over ground from the velocity.
    pub(super) fn gps_raw(&self) -> GPS_RAW_INT_DATA {
        let ([lat, lon], alt, _) = self.global();
        let [vn, ve, _] = self.velocity_ned;
        let ground_speed = f64::from(vn).hypot(f64::from(ve));
        let cog = if ground_speed > 0.0 {
            let deg = f64::from(ve)
                .atan2(f64::from(vn))
                .to_degrees()
                .rem_euclid(360.0);
            (deg * 100.0).round().min(35_999.0) as u16
        } else {
            u16::MAX
        };
        GPS_RAW_INT_DATA {
            time_usec: u64::from(self.time_ms) * 1000,
            lat,
            lon,
            alt,
            eph: 100,
            epv: 100,
            vel: (ground_speed * 100.0).round().min(65_534.0) as u16,
            cog,
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            satellites_visible: 12,
            alt_ellipsoid: alt,
            h_acc: 10,
            v_acc: 10,
            vel_acc: 10,
            hdg_acc: 0,
            yaw: 0,
        }
    }

    /// ATTITUDE (#30).
    pub(super) fn attitude(&self) -> ATTITUDE_DATA {
        // Facing north; a multicopter tilts its thrust to its commanded
        // acceleration; the discrete world is level.
        let (roll, pitch) = self.world.body().map_or((0.0, 0.0), |b| b.roll_pitch());
        ATTITUDE_DATA {
            time_boot_ms: self.time_ms,
            roll: roll as f32,
            pitch: pitch as f32,
            ..ATTITUDE_DATA::default()
        }
    }

    fn landed_state(&self) -> MavLandedState {
        if !self.airborne {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else if self.mode == Mode::Land {
            MavLandedState::MAV_LANDED_STATE_LANDING
        } else if self.mode == Mode::Takeoff {
            MavLandedState::MAV_LANDED_STATE_TAKEOFF
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        }
    }

    /// EXTENDED_SYS_STATE (#245): the landed state.
    pub(super) fn extended_sys_state(&self) -> EXTENDED_SYS_STATE_DATA {
        EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: self.landed_state(),
        }
    }

    /// HOME_POSITION (#242).
    pub(super) fn home_position(&self) -> HOME_POSITION_DATA {
        // Home is the episode's start, on the ground.
        let [lat, lon] = self.origin.place_e7(self.home[1], self.home[0]);
        let ned = wire::ned_from_world([self.home[0] as f32, self.home[1] as f32, 0.0]);
        HOME_POSITION_DATA {
            latitude: lat,
            longitude: lon,
            altitude: (self.cfg.origin.alt_m * 1000.0).round() as i32,
            x: ned[0],
            y: ned[1],
            z: 0.0,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: u64::from(self.time_ms) * 1000,
        }
    }

    /// SYSTEM_TIME (#2).
    pub(super) fn system_time(&self) -> SYSTEM_TIME_DATA {
        // No wall clock in the simulator: the UNIX time is unknown (0).
        SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: self.time_ms,
        }
    }

    /// The camera's report this tick: the target's offset from the vehicle
    /// (NED) when the world says it is visible, else `position_valid` 0.
    /// A camera that sends its frames (`camera.rs`) reports no position:
    /// the report is the frame's stamp.
    pub(super) fn landing_target(&self) -> LANDING_TARGET_DATA {
        let sensed = self.world.sense();
        let rel = sensed.target_from_uav.filter(|_| self.camera.is_none());
        let rel_world = rel.map_or([0.0; 3], |r| [r.x as f32, r.y as f32, r.z as f32]);
        let ned = wire::ned_from_world(rel_world);
        let (angle_x, angle_y, distance) = rel.map_or((0.0, 0.0, 0.0), |r| {
            let depth = -r.z;
            (
                r.x.atan2(depth) as f32,
                r.y.atan2(depth) as f32,
                r.norm() as f32,
            )
        });
        LANDING_TARGET_DATA {
            time_usec: u64::from(self.time_ms) * 1000,
            angle_x,
            angle_y,
            distance,
            size_x: 0.0,
            size_y: 0.0,
            target_num: 0,
            frame: MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            q: [1.0, 0.0, 0.0, 0.0],
            mavtype: LandingTargetType::LANDING_TARGET_TYPE_VISION_OTHER,
            position_valid: if rel.is_some() {
                MavBool::MAV_BOOL_TRUE
            } else {
                MavBool::MAV_BOOL_FALSE
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::MavCmd;

    #[test]
    fn the_battery_drains_while_armed_down_to_its_floor() {
        let mut b = Harness::new(false);
        assert_eq!(b.v.sys_status().battery_remaining, 100);
        assert_eq!(b.v.sys_status().voltage_battery, 16_800);
        b.result(GCS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        let ticks = BATTERY_MS_PER_PERCENT / u64::from(b.v.cfg.tick_ms);
        for _ in 0..ticks {
            b.tick();
        }
        assert_eq!(b.v.sys_status().battery_remaining, 99);
        b.v.armed_ms = 10 * 3600 * 1000;
        assert_eq!(b.v.sys_status().battery_remaining, BATTERY_MIN_PERCENT);
    }
}
