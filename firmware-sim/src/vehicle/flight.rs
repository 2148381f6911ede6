//! Flight by mode, one world tick at a time: offboard flies toward the
//! controller's setpoint, hold stays, land descends, return to launch flies home
//! at its altitude and then lands; below the world, the ground phase
//! ([`super::ground`]) flies the takeoff's climb and the landing's last
//! descent instead. The world's dynamics decide how
//! ([`world::dynamics`]): one discrete move by the world's rules, or a
//! multicopter's tick through [`World::fly`]. Here too the episode ends
//! (the world is done, or the vehicle landed) and the world is reset for
//! the next seed.
//!
//! [`World::fly`]: world::World::fly

use runtime::link::mavlink::dialects::common::MavSeverity;
use runtime::link::wire::{self, px4};
use world::Action;

use super::offboard::ShieldReports;
use super::Vehicle;

/// The vehicle's flight mode (PX4's names and custom-mode encoding).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// AUTO.LOITER ("Hold"): stays where it is.
    Hold,
    /// OFFBOARD: flies the controller's setpoints.
    Offboard,
    /// AUTO.LAND: descends a level per tick to the lowest level, then
    /// below the world to the ground ([`super::ground`]).
    Land,
    /// AUTO.RTL: flies to home at its altitude, then lands.
    ReturnToLaunch,
    /// AUTO.TAKEOFF: climbs from the ground to the world's start level, then
    /// holds ([`super::ground`]).
    Takeoff,
}

impl Mode {
    /// PX4's custom mode (main and sub mode) for HEARTBEAT.
    pub(super) fn custom_mode(self) -> u32 {
        match self {
            Mode::Hold => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
            Mode::Offboard => px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            Mode::Land => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND),
            Mode::ReturnToLaunch => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_RTL),
            Mode::Takeoff => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_TAKEOFF),
        }
    }
}

impl Vehicle {
    /// Every mode change: whoever asked for it, the failsafe is over (the
    /// failsafe's own sets it again after).
    pub(super) fn set_mode(&mut self, mode: Mode) {
        // A new mode's hold (or a reposition's) starts where it is set.
        self.velocity_goal = None;
        self.accel_velocity = None;
        self.hold_at = None;
        self.mode = mode;
        self.failsafe = false;
    }

    /// The tick's flight: below the world, the ground phase's; else the
    /// world steps while an episode is in flight (but not on the tick that
    /// engaged offboard, whose answer is the controller's first decision);
    /// with none in flight, a landing or a return to launch comes down from
    /// where the vehicle is.
    pub(super) fn fly_by_mode(&mut self) {
        if self.fly_ground_phase() {
            return;
        }
        if self.started {
            if self.skip_step {
                // The tick that engaged offboard: the world is still at tick 0,
                // and the first decision is the answer to the telemetry below;
                // unless offboard came while this tick waited for its answer
                // (a retried request), and the answer is a decision already,
                // which comes with the controller's shield reports for the tick (a
                // hold has none): then the world flies it, or the controller's
                // first decision would be lost and its second flown first.
                self.skip_step = false;
                let stamped = Some(self.time_ms);
                if self.engaged_mid_tick && self.shield.stamped(stamped) {
                    self.step_world();
                }
                self.engaged_mid_tick = false;
            } else {
                self.step_world();
            }
        } else if self.airborne && matches!(self.mode, Mode::Land | Mode::ReturnToLaunch) {
            // No episode in flight: the world is not stepping, so the
            // vehicle is at home and its start level, and comes down from
            // there.
            if self.mode != Mode::Land {
                self.set_mode(Mode::Land);
                self.state_changed = true;
            }
            self.begin_last_descent();
        }
    }

    /// PX4's COM_DISARM_LAND: disarmed once the time after touchdown has
    /// passed, on the ground.
    pub(super) fn disarm_after_landing(&mut self) {
        if self
            .disarm_at_ms
            .is_some_and(|t| self.time_ms >= t && !self.airborne)
        {
            self.disarm_at_ms = None;
            self.armed = false;
            self.state_changed = true;
            self.statustext = Some((
                MavSeverity::MAV_SEVERITY_INFO,
                "Disarmed by auto disarm on land".into(),
            ));
        }
    }

    /// One world tick in the vehicle's mode: a multicopter's through
    /// [`Vehicle::fly_world`], else one discrete move by the world's rules.
    fn step_world(&mut self) {
        if self.mode == Mode::Land && self.at_lowest_level() {
            self.begin_last_descent();
            return;
        }
        if self.world.body().is_some() {
            self.fly_world();
            return;
        }
        let now = self.world.uav_position();
        let action = match self.mode {
            Mode::Offboard => self.offboard_goal().map_or(Action::Hold, |goal| {
                let t = wire::world_from_ned(goal.ned);
                self.action_toward([f64::from(t[0]), f64::from(t[1]), f64::from(t[2])])
            }),
            // A reposition's place, else where it is (a takeoff is over
            // before the world flies).
            Mode::Hold | Mode::Takeoff => self.hold_at.map_or(Action::Hold, |h| {
                self.action_toward([f64::from(h[0]), f64::from(h[1]), f64::from(h[2])])
            }),
            Mode::Land => Action::Down,
            Mode::ReturnToLaunch => {
                match self.action_toward([self.home[0], self.home[1], now.z]) {
                    Action::Hold => {
                        // Home: land from here.
                        self.set_mode(Mode::Land);
                        self.state_changed = true;
                        if self.at_lowest_level() {
                            self.begin_last_descent();
                            return;
                        }
                        Action::Down
                    }
                    a => a,
                }
            }
        };
        self.world.step(action);
        self.counters.ticks += 1;
        let moved = self.world.uav_position() - now;
        let per_s = 1000.0 / f64::from(self.cfg.tick_ms.max(1));
        self.velocity_ned = wire::ned_from_world([
            (moved.x * per_s) as f32,
            (moved.y * per_s) as f32,
            (moved.z * per_s) as f32,
        ]);
        if self.world.done() {
            self.end_episode(true);
        }
    }

    /// One tick of a multicopter ([`World::fly`]): offboard flies the
    /// controller's setpoint with its feed-forward; hold brakes and stays where
    /// it began; land descends at the descent limit; return to launch flies
    /// home at its altitude, then lands.
    fn fly_world(&mut self) {
        let est = self.world.estimate();
        let here = [est.x as f32, est.y as f32, est.z as f32];
        let controller = match self.mode {
            Mode::Offboard => self.offboard_goal(),
            _ => None,
        };
        let acceleration = controller.map_or([0.0; 3], |g| wire::world_from_ned(g.acc));
        // Hold, or offboard without a setpoint yet: stay where that began.
        if controller.is_some() || matches!(self.mode, Mode::Land | Mode::ReturnToLaunch) {
            self.hold_at = None;
        }
        let sp = match (self.mode, controller) {
            (Mode::Offboard, Some(goal)) => base::Setpoint {
                position_m: wire::world_from_ned(goal.ned),
                velocity_m_s: wire::world_from_ned(goal.vel),
            },
            (Mode::Offboard | Mode::Hold | Mode::Takeoff, _) => {
                base::Setpoint::hold(*self.hold_at.get_or_insert(here))
            }
            (Mode::Land, _) => {
                // Below the band's floor, so the descent never slows; the
                // touchdown is at the floor.
                let floor = self.cfg.scenario.uav.h_min_m as f32 - 1.0;
                base::Setpoint::hold([here[0], here[1], floor])
            }
            (Mode::ReturnToLaunch, _) => {
                let home = [self.home[0] as f32, self.home[1] as f32, here[2]];
                let off = ((home[0] - here[0]).powi(2) + (home[1] - here[1]).powi(2)).sqrt();
                let slow = self.world.body().is_some_and(|b| b.velocity.norm() < 0.5);
                if off < 0.5 && slow {
                    self.set_mode(Mode::Land);
                    self.state_changed = true;
                }
                base::Setpoint::hold(home)
            }
        };
        self.world.fly_with_acceleration(sp, acceleration);
        self.counters.ticks += 1;
        if let Some(b) = self.world.body() {
            let v = b.velocity;
            self.velocity_ned = wire::ned_from_world([v.x as f32, v.y as f32, v.z as f32]);
        }
        if self.world.done() {
            self.end_episode(true);
        }
    }

    /// On the ground: at the lowest level (discrete), or at the band's
    /// floor (multicopter).
    fn at_lowest_level(&self) -> bool {
        let spec = &self.cfg.scenario.uav;
        let z = self.world.uav_position().z;
        if self.world.body().is_some() {
            return z <= spec.h_min_m;
        }
        z <= spec.h_min_m + 0.5 * spec.level_step_m()
    }

    /// Landed: the episode in flight (if any) ends here, and the vehicle
    /// disarms after COM_DISARM_LAND.
    pub(super) fn touchdown(&mut self) {
        self.counters.landings += 1;
        self.statustext = Some((MavSeverity::MAV_SEVERITY_INFO, "Landing detected".into()));
        if self.started {
            self.end_episode(false);
        }
        self.airborne = false;
        self.ground = super::Ground::Landed;
        self.set_mode(Mode::Hold);
        self.state_changed = true;
        self.disarm_at_ms = self
            .cfg
            .disarm_after_land_ms
            .map(|d| self.time_ms.saturating_add(d));
    }

    /// One discrete move toward `target` (world frame): [`World::action_toward`].
    fn action_toward(&self, target: [f64; 3]) -> Action {
        self.world
            .action_toward(nalgebra::Vector3::new(target[0], target[1], target[2]))
    }

    /// The episode ends (the world is done, or the vehicle landed): its
    /// metrics are recorded and the world is reset for the next seed.
    fn end_episode(&mut self, disarm: bool) {
        self.results
            .push(self.world.tally().metrics(self.shield.reported));
        self.episode += 1;
        // The vehicle's own flight state, which the top-level machine
        // changes here as at every other phase change: it is on the
        // ground, holding, its episode over, and disarmed when the world
        // ended the flight (after a landing COM_DISARM_LAND disarms it).
        // The multicopter's hold point is kept: `fly_world` clears it as
        // soon as a controller's setpoint, a landing or a return flies.
        self.started = false;
        if disarm {
            self.armed = false;
        }
        self.airborne = false;
        // The reset puts it back on the ground, at the next start.
        self.ground = super::Ground::Landed;
        self.set_mode(Mode::Hold);
        self.velocity_ned = [0.0; 3];
        // The peers outlive the episode (their streams, sequence numbers
        // and reply budgets are the link's), but their setpoints were for
        // this episode's world: each is cleared, so that offboard needs a
        // fresh one.
        for i in 0..self.peers.len() {
            self.peers.get_mut(i).setpoint = None;
        }
        self.shield = ShieldReports::new();
        self.state_changed = true;
        match self.cfg.seeds.get(self.episode) {
            Some(&seed) => {
                self.world.reset(seed);
                self.camera = Vehicle::camera_for(self.cfg.camera, &self.world, seed);
                let start = self.world.uav_position();
                self.home = [start.x, start.y];
                self.fence.replaced();
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!("Episode {} done, landed", self.episode),
                ));
            }
            None => {
                self.finished = true;
                self.armed = false;
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_INFO,
                    "All episodes done, powering off".into(),
                ));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{
        MavCmd, MavLandedState, MavMessage, MavResult, MavType,
    };
    use world::Scenario;

    #[test]
    fn land_ends_the_episode_and_disarms_after_com_disarm_land() {
        let mut b = flying(false);
        b.tick();
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let mut ticks = 0;
        while b.v.airborne() {
            b.tick();
            ticks += 1;
            // Down the band to its floor, then to the ground (`ground.rs`).
            assert!(ticks < 100, "still in the air");
        }
        assert_eq!(b.v.results().len(), 1, "landing ended the episode");
        assert!(b.v.armed());
        for _ in 0..20 {
            b.tick();
        }
        assert!(!b.v.armed(), "auto-disarmed 2 s after landing");
        let landed = b
            .tick()
            .into_iter()
            .flat_map(|(_, m)| m)
            .find_map(|m| match m {
                MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
                _ => None,
            });
        assert!(matches!(
            landed,
            None | Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND)
        ));
    }

    #[test]
    fn a_multicopter_flies_its_setpoint_within_its_limits_then_returns_and_lands() {
        let mut scenario = Scenario::load("paper-n3").unwrap();
        scenario.dynamics = world::dynamics::Dynamics::preset("multicopter", 100).unwrap();
        let limit = scenario.dynamics.multicopter().unwrap().xy_vel_max_m_s as f32;
        let mut b = Harness::flying_as(scenario, false);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        let home = b.here();
        b.setpoint(FIRMWARE, 0, home);
        b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
        b.tick();
        // 30 m north (NED x), position only: no teleport, no more than the limit.
        let goal = [home[0] + 30.0, home[1], home[2]];
        let (mut fastest, mut first) = (0.0f32, None);
        for _ in 0..150 {
            b.setpoint(FIRMWARE, b.v.time_ms(), goal);
            b.tick();
            let v = b.v.local_position();
            first.get_or_insert(b.here()[0] - home[0]);
            fastest = fastest.max(v.vx.hypot(v.vy));
            assert!(v.vx.hypot(v.vy) <= limit * (1.0 + 1e-6), "{v:?}");
        }
        assert!(first.unwrap() < 0.05, "the first tick moved {first:?} m");
        assert!(
            fastest > 1.0 && (b.here()[0] - goal[0]).abs() < 0.1,
            "{:?}",
            b.here()
        );
        let tilt = b.v.attitude();
        assert!(
            tilt.roll.abs() < 1e-3,
            "flying north does not roll: {tilt:?}"
        );
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        for _ in 0..400 {
            b.tick();
        }
        assert!(!b.v.airborne());
        assert_eq!(b.v.counters().landings, 1);
    }

    #[test]
    fn return_to_launch_flies_home_then_lands() {
        let mut b = flying(false);
        let home = b.here();
        b.tick();
        b.setpoint(FIRMWARE, b.v.time_ms(), [home[0] - 8.0, home[1], home[2]]);
        for _ in 0..6 {
            b.tick();
        }
        assert_eq!(b.here()[0], home[0] - 8.0);
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        for _ in 0..100 {
            b.tick();
        }
        assert!(!b.v.airborne());
        assert_eq!(b.v.counters().landings, 1);
    }
}
