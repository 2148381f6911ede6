//! The ground phase the world lacks.
//!
//! The world begins every episode with the UAV in the air at its start
//! level and has no ground below its altitude band; a ground station
//! expects a PX4 vehicle on the ground at 0 m above home, climbing on a
//! takeoff and coming down to 0 on a landing. The vehicle adds that phase
//! around the world's, with the world frozen while it lasts (no tick of an
//! episode passes, so a lockstep flight still equals `eval` bit for bit):
//!
//! - on the ground ([`Ground::Landed`]) it sits under the world's UAV, at
//!   home's altitude: after every landing, and after every reset of the
//!   world (an episode the world ended puts it back on the ground, as a
//!   simulator's reset does, at the next episode's start);
//! - a flight from the ground (a takeoff, offboard, a reposition) first
//!   climbs to the world's start level at the multicopter's climb limit
//!   ([`Ground::Climbing`]); a takeoff shows PX4's AUTO.TAKEOFF meanwhile and
//!   holds at the top (AUTO.LOITER); offboard flies the controller's
//!   setpoints, and an episode begins, only once the climb is over;
//! - a landing that reaches the band's floor (or one with no episode in
//!   flight, from where the vehicle is) comes down the rest of the way at
//!   the descent limit ([`Ground::Descending`]) and touches down at 0.
//!
//! Telemetry reports the world's position less [`Vehicle::below_world_m`].
//! The speeds are the multicopter's vertical limits (PX4's
//! MPC_Z_VEL_MAX_UP and _DN), not MPC_TKO_SPEED's and MPC_LAND_SPEED's
//! gentler defaults, which would make a session's every cycle twice as long.

use world::dynamics::MulticopterSpec;

use super::{Mode, Vehicle};

/// Where the vehicle is while the world does not fly it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Ground {
    /// In the world's band: telemetry is the world's.
    Flying,
    /// On the ground, at home's altitude, under the world's UAV.
    Landed,
    /// Climbing to the world's UAV; this far below it, metres.
    Climbing(f64),
    /// Descending from the world's UAV to the ground; this far below it, metres.
    Descending(f64),
}

impl Vehicle {
    /// How far below the world's UAV the vehicle is, metres: what
    /// telemetry takes off the world's altitude.
    pub(super) fn below_world_m(&self) -> f64 {
        match self.ground {
            Ground::Flying => 0.0,
            Ground::Landed => self.world.estimate().z,
            Ground::Climbing(below) | Ground::Descending(below) => below,
        }
    }

    /// The multicopter whose limits the vehicle flies by: the scenario's,
    /// else the default one (the discrete world has none of its own).
    pub(super) fn multicopter_spec(&self) -> MulticopterSpec {
        self.cfg
            .scenario
            .dynamics
            .multicopter()
            .cloned()
            .unwrap_or_default()
    }

    /// Whether the world may fly the vehicle: it is neither on the ground
    /// nor climbing or descending below the world.
    pub(super) fn in_the_world(&self) -> bool {
        self.ground == Ground::Flying
    }

    /// A flight begins (a takeoff, offboard, a reposition): in the air from
    /// now on, climbing first when on the ground or on the way down to it.
    pub(super) fn lift_off(&mut self) {
        self.airborne = true;
        self.disarm_at_ms = None;
        self.ground = match self.ground {
            Ground::Landed => Ground::Climbing(self.world.estimate().z),
            Ground::Descending(below) => Ground::Climbing(below),
            flying_or_climbing => flying_or_climbing,
        };
    }

    /// The landing's last part: down from where the vehicle is to the
    /// ground.
    pub(super) fn begin_last_descent(&mut self) {
        self.ground = match self.ground {
            Ground::Landed => return,
            Ground::Flying => Ground::Descending(0.0),
            Ground::Climbing(below) | Ground::Descending(below) => Ground::Descending(below),
        };
    }

    /// One tick of the ground phase, if the vehicle is in it: `true` when
    /// the tick was its (the world does not step).
    pub(super) fn fly_ground_phase(&mut self) -> bool {
        let dt = f64::from(self.cfg.tick_ms.max(1)) / 1000.0;
        let spec = self.multicopter_spec();
        match self.ground {
            Ground::Flying => return false,
            Ground::Landed => self.velocity_ned = [0.0; 3],
            Ground::Climbing(below) if matches!(self.mode, Mode::Land | Mode::ReturnToLaunch) => {
                // Told to come down before the climb was over.
                self.ground = Ground::Descending(below);
            }
            Ground::Climbing(below) => {
                let up = spec.z_vel_max_up_m_s;
                if below > up * dt {
                    self.ground = Ground::Climbing(below - up * dt);
                    self.velocity_ned = [0.0, 0.0, -(up as f32)];
                } else {
                    self.ground = Ground::Flying;
                    self.velocity_ned = [0.0; 3];
                    self.climbed();
                }
            }
            Ground::Descending(below) => {
                let down = spec.z_vel_max_dn_m_s;
                let height = self.world.estimate().z - below;
                if height > down * dt {
                    self.ground = Ground::Descending(below + down * dt);
                    self.velocity_ned = [0.0, 0.0, down as f32];
                } else {
                    self.velocity_ned = [0.0; 3];
                    self.touchdown();
                }
            }
        }
        true
    }

    /// At the world's start level: a takeoff holds there (AUTO.LOITER, or
    /// flies on to MIS_TAKEOFF_ALT); offboard, or a reposition asked for
    /// during the climb, begins the episode.
    fn climbed(&mut self) {
        self.state_changed = true;
        if self.mode == Mode::Takeoff {
            self.set_mode(Mode::Hold);
            self.fly_on_to_takeoff_altitude();
        }
        if self.mode == Mode::Offboard || self.hold_at.is_some() {
            self.start_episode_if_idle();
            // Engaged ticks ago: this tick's answer is no first decision.
            self.engaged_mid_tick = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use runtime::link::mavlink::dialects::common::{MavCmd, MavLandedState, MavResult, MavType};

    use crate::vehicle::harness::{Harness, ARM, GCS, OFFBOARD};
    use crate::vehicle::Mode;

    /// The altitude above home GLOBAL_POSITION_INT reports, metres, and
    /// EXTENDED_SYS_STATE's landed state, after one more tick.
    fn tick(b: &mut Harness) -> (f64, MavLandedState) {
        b.tick();
        let alt = f64::from(b.v.global_position().relative_alt) / 1000.0;
        (alt, b.v.extended_sys_state().landed_state)
    }

    /// A ground station armed on paper-n3.
    fn armed() -> Harness {
        let mut b = Harness::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM),
            MavResult::MAV_RESULT_ACCEPTED
        );
        b
    }

    /// On the ground the vehicle reads 0 m above home; a takeoff climbs to
    /// the world's start level no faster than the climb limit, shows
    /// AUTO.TAKEOFF on the way and holds at the top, with no world tick
    /// spent; a landing comes down to 0 and the vehicle is on the ground.
    #[test]
    fn a_takeoff_climbs_from_the_ground_and_a_landing_comes_back_to_it() {
        let mut b = armed();
        let (alt, state) = tick(&mut b);
        assert!(alt.abs() < 1e-3, "landed at {alt} m above home");
        assert_eq!(state, MavLandedState::MAV_LANDED_STATE_ON_GROUND);
        let start = b.v.world().uav_position().z;
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(b.v.mode(), Mode::Takeoff);
        let dt = f64::from(b.v.tick_ms()) / 1000.0;
        let up = b.v.multicopter_spec().z_vel_max_up_m_s;
        let (mut last, mut ticks) = (0.0, 0);
        while b.v.mode() == Mode::Takeoff {
            let (alt, state) = tick(&mut b);
            assert!(
                alt - last <= up * dt + 1e-3,
                "climbed {} m in a tick",
                alt - last
            );
            assert!(alt >= last - 1e-3 && alt <= start + 1e-3, "{alt} m");
            assert_ne!(state, MavLandedState::MAV_LANDED_STATE_ON_GROUND);
            (last, ticks) = (alt, ticks + 1);
            assert!(ticks < 1000, "the climb never ends");
        }
        assert_eq!(b.v.mode(), Mode::Hold);
        assert!(
            f64::from(ticks) >= start / (up * dt) - 1.0,
            "{ticks} ticks for {start} m"
        );
        let (alt, state) = tick(&mut b);
        assert!(
            (alt - start).abs() < 1e-3,
            "held at {alt} m, the start level is {start} m"
        );
        assert_eq!(state, MavLandedState::MAV_LANDED_STATE_IN_AIR);
        assert_eq!(b.v.world().tick(), 0, "the climb is no tick of the world");
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let mut ticks = 0;
        while b.v.airborne() {
            let (alt, state) = tick(&mut b);
            assert!(alt > -1e-3 && alt <= last + 1e-3, "{alt} m");
            if b.v.airborne() {
                assert_eq!(state, MavLandedState::MAV_LANDED_STATE_LANDING);
            }
            (last, ticks) = (alt, ticks + 1);
            assert!(ticks < 1000, "the landing never ends");
        }
        let (alt, state) = tick(&mut b);
        assert!(alt.abs() < 1e-3, "landed at {alt} m above home");
        assert_eq!(state, MavLandedState::MAV_LANDED_STATE_ON_GROUND);
    }

    /// A takeoff during the landing's last descent climbs back up from
    /// where the vehicle is, and holds at the start level.
    #[test]
    fn a_takeoff_during_the_last_descent_climbs_back() {
        let mut b = armed();
        b.take_off(GCS);
        let start = b.v.world().uav_position().z;
        b.result(GCS, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
        let mut ticks = 0;
        while tick(&mut b).0 > 0.5 * start {
            ticks += 1;
            assert!(ticks < 1000, "the landing never gets half way");
        }
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let low = tick(&mut b).0;
        assert!(low > 0.0 && low < start, "{low} m");
        while b.v.mode() == Mode::Takeoff {
            b.tick();
        }
        let (alt, state) = tick(&mut b);
        assert!((alt - start).abs() < 1e-3, "{alt} m");
        assert_eq!(state, MavLandedState::MAV_LANDED_STATE_IN_AIR);
        assert_eq!(b.v.counters().landings, 0, "it never touched down");
    }

    /// Offboard is refused while a takeoff climbs (the hold setpoints a
    /// client streams would be from part of the way up), with a reason,
    /// and accepted at the top.
    #[test]
    fn offboard_waits_for_the_takeoffs_climb() {
        let mut b = armed();
        b.result(GCS, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]);
        let here = b.here();
        b.setpoint(GCS, b.v.time_ms(), here);
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        while b.v.mode() == Mode::Takeoff {
            b.tick();
        }
        let here = b.here();
        b.setpoint(GCS, b.v.time_ms(), here);
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_ACCEPTED
        );
    }

    /// Offboard from the ground climbs first, then flies the controller's
    /// setpoints, and the episode begins only at the top.
    #[test]
    fn offboard_from_the_ground_climbs_then_flies() {
        let mut b = armed();
        let here = b.here();
        assert!(here[2].abs() < 1e-3, "on the ground at NED z {}", here[2]);
        b.setpoint(GCS, 0, here);
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let mut ticks = 0;
        while b.here()[2] > -(b.v.world().uav_position().z as f32) + 1e-3 {
            let here = b.here();
            b.setpoint(GCS, b.v.time_ms(), here);
            b.tick();
            assert_eq!(b.v.world().tick(), 0, "the world flew during the climb");
            ticks += 1;
            assert!(ticks < 1000, "the climb never ends");
        }
        let top = b.here();
        b.setpoint(GCS, b.v.time_ms(), [top[0] - 10.0, top[1], top[2]]);
        for _ in 0..3 {
            b.tick();
        }
        assert!(b.v.world().tick() > 0, "the episode never began");
        assert!(b.here()[0] < top[0], "offboard's setpoint was not flown");
    }
}
