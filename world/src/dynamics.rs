//! How the UAV moves between decisions: the paper's discrete hop, or a
//! multicopter under PX4-like position control.
//!
//! In the paper's model ([`Dynamics::Discrete`], the default) the UAV is at
//! the end of its move one tick later: it teleports 2 m (20 m/s at SITL's
//! 0.1 s tick) or a whole 5 m level. [`Dynamics::Multicopter`] flies each
//! move instead: the move becomes a position setpoint with a velocity
//! feed-forward ([`base::Setpoint`], the one the firmware sends), and a
//! point mass follows it at [`MulticopterSpec::physics_hz`] for one decision
//! period, within PX4's velocity, acceleration and jerk limits:
//!
//! - position loop: `v_sp = P (p_sp - p) + v_ff`, the horizontal part
//!   saturated at `MPC_XY_VEL_MAX`, the vertical at `MPC_Z_VEL_MAX_UP/DN`,
//!   and both at the speed that can still stop at the setpoint with half
//!   the acceleration limit, `sqrt(a |p_sp - p|)` (what PX4's trajectory
//!   smoothing does for a far setpoint), unless the feed-forward is faster;
//! - velocity loop: `a_sp = P_v (v_sp - v)`, capped at `sqrt(2 J |dv|)` so
//!   the jerk-limited acceleration can come back to zero before the
//!   velocity reaches its setpoint (no overshoot past the limits), then at
//!   `MPC_ACC_HOR_MAX` horizontally and `MPC_ACC_UP_MAX/DOWN_MAX`
//!   vertically; plus the vehicle's own drag at its air speed, which thrust
//!   cancels;
//! - collision prevention (PX4's `CP_DIST`, which PX4 ships off and we turn
//!   on at 1 m): the velocity setpoint's closing speed on each known
//!   building is capped at `sqrt(a d)`, `d` the gap to its wall (or roof,
//!   from above) beyond the clearance, less what the vehicle covers while
//!   the jerk limit builds its braking; once stopping in that gap needs a
//!   quarter of the acceleration limit, the brakes go on at what it needs.
//!   The discrete policies assume a move stops dead; at 12 m/s a
//!   multicopter needs 14 m to stop, and without this `paper-n5.tfdqn`
//!   crashes in 77 of 100 paper-n5 episodes at 10 Hz, greedy in 51
//!   (docs/results/dynamics/paper-n5-no-cp-*.json);
//! - the commanded acceleration moves toward `a_sp` by at most
//!   `MPC_JERK_MAX` per second;
//! - the air pushes back: `a = a_cmd - k (v - w)` with the wind `w` (a mean
//!   plus seeded gusts, a first-order Gauss-Markov process per axis). The
//!   controller thrusts against its drag and the mean wind, which is what
//!   PX4's velocity integrator (`MPC_XY_VEL_I_ACC`) settles to in a steady
//!   wind; the gusts it does not cancel, so a gust `g` leaves a hover
//!   offset of `k |g| / (P_v P)` (0.3 m in a 2 m/s gust with the
//!   defaults), and collision prevention budgets its braking against
//!   the gust's push.
//!
//! What the vehicle believes (its position estimate, which the policy sees
//! and the setpoint starts from) is the truth plus a Gauss-Markov error of
//! standard deviation [`MulticopterSpec::position_noise_m`]; the camera
//! reports what it saw [`MulticopterSpec::camera_latency_ticks`] decisions
//! earlier. Everything the world judges (footprint, occlusion, collision)
//! is judged at the true continuous pose, and a collision anywhere on the
//! flown path counts ([`crate::World::fly`]).
//!
//! The defaults are PX4 v1.14's multicopter parameter defaults, named after
//! them. Not modelled: attitude dynamics (the tilt follows the commanded
//! acceleration at once), motor limits, ground effect, the velocity loop's
//! integrator (only its steady state in a mean wind), yaw.

use nalgebra::Vector3;

use crate::geometry::Cylinder;
use crate::rng::Rng;

/// Standard gravity, m/s², for the attitude a horizontal acceleration needs.
pub const GRAVITY_M_S2: f64 = 9.806_65;

/// Correlation time of the position-estimate error, seconds: a GNSS error
/// wanders over about a second rather than jumping every sample.
pub const POSITION_NOISE_TAU_S: f64 = 1.0;

/// How the UAV moves between decisions.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Dynamics {
    /// The paper's model: one tick later the UAV is at its move's end.
    #[default]
    Discrete,
    /// A point-mass multicopter under PX4-like position control.
    Multicopter(MulticopterSpec),
    /// The discrete hop relaxed to bound this multicopter: the clairvoyant
    /// oracle's world under a multicopter ([`Dynamics::hop_bound`]). Each
    /// episode flies the hop with a move of
    /// [`MulticopterSpec::hop_bound_step_m`] and a hold allowed.
    HopBound(MulticopterSpec),
}

impl Dynamics {
    /// The multicopter's settings, if it is one.
    pub fn multicopter(&self) -> Option<&MulticopterSpec> {
        match self {
            Dynamics::Discrete | Dynamics::HopBound(_) => None,
            Dynamics::Multicopter(m) => Some(m),
        }
    }

    /// The hop that bounds this multicopter, or `None` for the hop itself.
    ///
    /// In one decision period the body covers at most
    /// `v = xy_vel_max_m_s * tick_s` over the ground; over `k` periods, a
    /// disk of radius `k v`.
    /// The hop moves along one axis at a time, so `k` moves of length `s`
    /// reach (on their grid) the diamond `|dx| + |dy| <= k s`, which holds
    /// that disk once `s = sqrt(2) v`. With a hold allowed, and a level a
    /// tick (more than any shipped multicopter climbs in a period), the hop
    /// can be wherever the body can, and the oracle flying it (which knows
    /// the target's path and flies truth, no estimate error, no camera
    /// latency) sees at least what any flight of the multicopter sees on
    /// the same episode. A relaxation, not a proof: the hop's places are a
    /// grid `s` apart, so the body can stand between two of them, and gusts
    /// can push the body past its speed limit for a moment
    /// (docs/dynamics.md, "The ceiling under a multicopter").
    pub fn hop_bound(&self) -> Option<Dynamics> {
        self.multicopter().map(|m| Dynamics::HopBound(m.clone()))
    }

    /// `"discrete"` or `"multicopter"`.
    pub fn name(&self) -> &'static str {
        match self {
            Dynamics::Discrete => "discrete",
            Dynamics::Multicopter(_) => "multicopter",
            Dynamics::HopBound(_) => "hop-bound",
        }
    }

    /// The presets the CLI's `--dynamics` names, with a decision period of
    /// `tick_ms`: `discrete`; `multicopter` ([`MulticopterSpec::default`]);
    /// `windy`, the same in a 5 m/s wind from the west with 2 m/s gusts
    /// (4 s), a 0.3 m position-estimate error and the camera one decision
    /// late. A scenario's own `[dynamics]` can set any of these fields.
    pub fn preset(name: &str, tick_ms: u32) -> Option<Dynamics> {
        let calm = MulticopterSpec {
            tick_ms,
            ..MulticopterSpec::default()
        };
        match name {
            "discrete" => Some(Dynamics::Discrete),
            "multicopter" => Some(Dynamics::Multicopter(calm)),
            "windy" => Some(Dynamics::Multicopter(MulticopterSpec {
                wind: WindSpec {
                    mean_m_s: 5.0,
                    from_deg: 270.0,
                    gust_m_s: 2.0,
                    gust_tau_s: 4.0,
                },
                position_noise_m: 0.3,
                camera_latency_ticks: 1,
                ..calm
            })),
            _ => None,
        }
    }

    /// The names [`Dynamics::preset`] knows.
    pub const PRESETS: [&'static str; 3] = ["discrete", "multicopter", "windy"];
}

/// Wind: a steady mean plus gusts.
#[derive(Clone, Debug, PartialEq)]
pub struct WindSpec {
    /// Mean wind speed, m/s.
    pub mean_m_s: f64,
    /// Where the mean wind blows from, degrees clockwise from north (a
    /// meteorologist's direction: 270 blows toward the east).
    pub from_deg: f64,
    /// Standard deviation of the gusts on each horizontal axis, m/s.
    pub gust_m_s: f64,
    /// Correlation time of the gusts, seconds.
    pub gust_tau_s: f64,
}

impl WindSpec {
    /// No wind.
    pub const CALM: WindSpec = WindSpec {
        mean_m_s: 0.0,
        from_deg: 0.0,
        gust_m_s: 0.0,
        gust_tau_s: 2.0,
    };

    /// The mean wind as a world-frame velocity (x east, y north).
    pub fn mean(&self) -> Vector3<f64> {
        let to = (self.from_deg + 180.0).to_radians();
        Vector3::new(self.mean_m_s * to.sin(), self.mean_m_s * to.cos(), 0.0)
    }
}

/// A multicopter's limits and gains (with the PX4 parameter each stands for).
#[derive(Clone, Debug, PartialEq)]
pub struct MulticopterSpec {
    /// Decision period, milliseconds: one tick of the world (SITL's `--tick-ms`).
    pub tick_ms: u32,
    /// Physics steps per second.
    pub physics_hz: u32,
    /// Horizontal speed limit, m/s (PX4 `MPC_XY_VEL_MAX`).
    pub xy_vel_max_m_s: f64,
    /// Climb rate limit, m/s (PX4 `MPC_Z_VEL_MAX_UP`).
    pub z_vel_max_up_m_s: f64,
    /// Descent rate limit, m/s (PX4 `MPC_Z_VEL_MAX_DN`).
    pub z_vel_max_dn_m_s: f64,
    /// Horizontal acceleration limit, m/s² (PX4 `MPC_ACC_HOR_MAX`).
    pub acc_hor_max_m_s2: f64,
    /// Upward acceleration limit, m/s² (PX4 `MPC_ACC_UP_MAX`).
    pub acc_up_max_m_s2: f64,
    /// Downward acceleration limit, m/s² (PX4 `MPC_ACC_DOWN_MAX`).
    pub acc_down_max_m_s2: f64,
    /// Jerk limit, m/s³ (PX4 `MPC_JERK_MAX`).
    pub jerk_max_m_s3: f64,
    /// Horizontal position gain, 1/s (PX4 `MPC_XY_P`).
    pub xy_p: f64,
    /// Vertical position gain, 1/s (PX4 `MPC_Z_P`).
    pub z_p: f64,
    /// Horizontal velocity gain, 1/s (PX4 `MPC_XY_VEL_P_ACC`).
    pub xy_vel_p: f64,
    /// Vertical velocity gain, 1/s (PX4 `MPC_Z_VEL_P_ACC`).
    pub z_vel_p: f64,
    /// Linear drag per unit mass, 1/s (not a PX4 parameter: about what a
    /// 1.5 kg quadrotor's rotor drag gives).
    pub drag_per_s: f64,
    /// The wind.
    pub wind: WindSpec,
    /// Standard deviation of the position estimate's error on each axis, metres.
    pub position_noise_m: f64,
    /// Decisions between what the camera sees and its report reaching the policy.
    pub camera_latency_ticks: u32,
    /// Clearance collision prevention keeps from every known building,
    /// metres (PX4 `CP_DIST`); 0 turns it off.
    pub collision_prevention_m: f64,
}

impl Default for MulticopterSpec {
    /// PX4 v1.14's defaults, a 0.1 s decision period at 250 Hz physics, no
    /// wind, an exact estimate and an instant camera.
    fn default() -> MulticopterSpec {
        MulticopterSpec {
            tick_ms: 100,
            physics_hz: 250,
            xy_vel_max_m_s: 12.0,
            z_vel_max_up_m_s: 3.0,
            z_vel_max_dn_m_s: 1.5,
            acc_hor_max_m_s2: 5.0,
            acc_up_max_m_s2: 4.0,
            acc_down_max_m_s2: 3.0,
            jerk_max_m_s3: 8.0,
            xy_p: 0.95,
            z_p: 1.0,
            xy_vel_p: 1.8,
            z_vel_p: 4.0,
            drag_per_s: 0.25,
            wind: WindSpec::CALM,
            position_noise_m: 0.0,
            camera_latency_ticks: 0,
            collision_prevention_m: 1.0,
        }
    }
}

impl MulticopterSpec {
    /// Physics steps per decision (at least one).
    pub fn substeps(&self) -> u32 {
        (u64::from(self.physics_hz) * u64::from(self.tick_ms))
            .div_ceil(1000)
            .max(1) as u32
    }

    /// One decision period, seconds.
    pub fn tick_s(&self) -> f64 {
        f64::from(self.tick_ms) / 1000.0
    }

    /// The share of the speed limit a flyable move asks for: the rest is
    /// room to accelerate and brake within the tick.
    pub const FLYABLE_SHARE: f64 = 2.0 / 3.0;

    /// The shortest decision period, whole milliseconds, in which this
    /// multicopter flies a move of `step_m` at no more than
    /// [`MulticopterSpec::FLYABLE_SHARE`] of its speed limit (250 ms for
    /// the paper's 2 m move at PX4's 12 m/s).
    pub fn flyable_tick_ms(&self, step_m: f64) -> u32 {
        self.least_tick_ms(step_m, Self::FLYABLE_SHARE)
    }

    /// The shortest decision period, whole milliseconds, in which a move
    /// of `step_m` asks at most `share` of the speed limit.
    pub fn least_tick_ms(&self, step_m: f64, share: f64) -> u32 {
        let v = share * self.xy_vel_max_m_s;
        // A hair under, so that a period the arithmetic lands on exactly
        // (250.000...01 ms) is not rounded up past it.
        (1000.0 * step_m / v * (1.0 - 1e-12))
            .ceil()
            .clamp(1.0, f64::from(u32::MAX)) as u32
    }

    /// The move of the hop that bounds this multicopter, metres:
    /// `sqrt(2) * xy_vel_max_m_s * tick_s` ([`Dynamics::hop_bound`] says why).
    pub fn hop_bound_step_m(&self) -> f64 {
        std::f64::consts::SQRT_2 * self.xy_vel_max_m_s * self.tick_s()
    }
}

/// A setpoint in the world frame, `f64`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Where to be, metres.
    pub position: Vector3<f64>,
    /// Velocity feed-forward, m/s.
    pub velocity: Vector3<f64>,
    /// Acceleration feed-forward, m/s² (PX4's offboard acceleration
    /// setpoint): added to what the velocity loop asks, before collision
    /// prevention and the limits. Zero for every setpoint a move becomes.
    pub acceleration: Vector3<f64>,
}

impl From<base::Setpoint> for Target {
    fn from(sp: base::Setpoint) -> Target {
        let v = |a: [f32; 3]| Vector3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]));
        Target {
            position: v(sp.position_m),
            velocity: v(sp.velocity_m_s),
            acceleration: Vector3::zeros(),
        }
    }
}

/// The multicopter's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// True position, metres (z altitude).
    pub position: Vector3<f64>,
    /// True velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Acceleration the thrust commands (before drag), m/s².
    pub acceleration: Vector3<f64>,
    /// The gusts now (added to the mean wind), m/s.
    pub gust: Vector3<f64>,
    /// The position estimate's error now, metres.
    pub estimate_error: Vector3<f64>,
}

/// A building as collision prevention sees it: where it is and how fast it
/// moves (m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen {
    /// Where it is now.
    pub cylinder: Cylinder,
    /// Its velocity, m/s (zero for a fixed one).
    pub velocity: Vector3<f64>,
}

/// Where a building is, as collision prevention judges it.
enum Facing {
    /// Its wall faces the vehicle: the unit vector toward its axis and the
    /// gap to the wall beyond the clearance (negative inside it).
    Wall { u: Vector3<f64>, gap: f64 },
    /// The vehicle is above its roof plus the clearance: the gap to that,
    /// and whether the vehicle is over the roof's clearance disk.
    Roof { over: bool, gap: f64 },
}

/// `v` with its horizontal part no longer than `max`.
fn cap_xy(v: &mut Vector3<f64>, max: f64) {
    let n = v.xy().norm();
    if n > max {
        let k = max / n;
        v.x *= k;
        v.y *= k;
    }
}

/// One first-order Gauss-Markov step of standard deviation `std` over `dt`
/// with correlation time `tau` (exact discretisation).
fn markov(x: f64, std: f64, dt: f64, tau: f64, rng: &mut Rng) -> f64 {
    let phi = (-dt / tau.max(1e-9)).exp();
    x * phi + std * (1.0 - phi * phi).sqrt() * rng.normal()
}

impl Body {
    /// At rest at `position`, with gusts and estimate error drawn from their
    /// steady state.
    pub fn at_rest(position: Vector3<f64>, spec: &MulticopterSpec, rng: &mut Rng) -> Body {
        let mut b = Body {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            gust: Vector3::zeros(),
            estimate_error: Vector3::zeros(),
        };
        if spec.wind.gust_m_s > 0.0 {
            b.gust.x = spec.wind.gust_m_s * rng.normal();
            b.gust.y = spec.wind.gust_m_s * rng.normal();
        }
        if spec.position_noise_m > 0.0 {
            for i in 0..3 {
                b.estimate_error[i] = spec.position_noise_m * rng.normal();
            }
        }
        b
    }

    /// What the vehicle believes its position is.
    pub fn estimate(&self) -> Vector3<f64> {
        self.position + self.estimate_error
    }

    /// How the vehicle faces `o`: toward its wall (unit vector, gap to the
    /// wall beyond the clearance) when it is not above its roof plus the
    /// clearance; else over or beside the roof (gap to the roof's
    /// clearance, and whether it is within the roof's clearance disk).
    fn facing(&self, o: &Seen, cp: f64) -> Facing {
        let c = &o.cylinder;
        let p = self.position;
        let off = c.center - p.xy();
        let dist = off.norm();
        if c.height_m + cp > p.z {
            let u = if dist > 1e-9 {
                Vector3::new(off.x / dist, off.y / dist, 0.0)
            } else {
                Vector3::zeros()
            };
            Facing::Wall {
                u,
                gap: dist - c.radius_m - cp,
            }
        } else {
            Facing::Roof {
                over: dist <= c.radius_m + cp,
                gap: p.z - c.height_m - cp,
            }
        }
    }

    /// The gap left once the acceleration has built up: at `closing` m/s,
    /// reaching `acc` under the jerk limit takes `acc / J`, and the vehicle
    /// covers `closing * acc / J` before braking in earnest.
    fn usable(gap: f64, closing: f64, acc: f64, spec: &MulticopterSpec) -> f64 {
        (gap - closing.max(0.0) * acc / spec.jerk_max_m_s3).max(0.0)
    }

    /// The gust's push toward a wall in direction `u`, m/s² (zero when it
    /// blows away from it): the drag the controller leaves uncancelled
    /// (it thrusts against the mean wind, not the gusts). Collision
    /// prevention budgets its braking against it, as a vehicle that
    /// measures the push (its accelerometer against the thrust it
    /// commands, as EKF2's drag fusion does) but cannot fly against it.
    fn gust_push(&self, spec: &MulticopterSpec, u: &Vector3<f64>) -> f64 {
        (spec.drag_per_s * self.gust.dot(u)).max(0.0)
    }

    /// `v_sp` with its closing speed on every building in `seen` capped so
    /// that the vehicle can stop `spec.collision_prevention_m` short of it,
    /// and no descent inside a wall's clearance.
    fn prevent_collisions(&self, spec: &MulticopterSpec, seen: &[Seen], v_sp: &mut Vector3<f64>) {
        let cp = spec.collision_prevention_m;
        if cp <= 0.0 {
            return;
        }
        for o in seen {
            match self.facing(o, cp) {
                Facing::Wall { u, gap } => {
                    let closing_now = (self.velocity - o.velocity).dot(&u);
                    let room = Self::usable(gap, closing_now, spec.acc_hor_max_m_s2, spec);
                    let left = (spec.acc_hor_max_m_s2 - self.gust_push(spec, &u)).max(0.0);
                    let cap = (left * room).sqrt();
                    let closing = (*v_sp - o.velocity).dot(&u);
                    if closing > cap {
                        *v_sp -= u * (closing - cap);
                    }
                    if gap <= 0.0 {
                        v_sp.z = v_sp.z.max(0.0);
                    }
                }
                Facing::Roof { over: true, gap } => {
                    let room = Self::usable(gap, -self.velocity.z, spec.acc_up_max_m_s2, spec);
                    let cap = (spec.acc_up_max_m_s2 * room).sqrt();
                    v_sp.z = v_sp.z.max(-cap);
                }
                Facing::Roof { over: false, .. } => {}
            }
        }
    }

    /// `a` with at least the deceleration that stops the vehicle's closing
    /// speed on each building in `seen` within its usable gap, once that
    /// deceleration reaches a quarter of the limit: the velocity loop alone
    /// lags a falling setpoint (1.4 m/s at 2.5 m/s² with `MPC_XY_VEL_P_ACC`)
    /// and would reach the wall still moving.
    fn brake_for(&self, spec: &MulticopterSpec, seen: &[Seen], a: &mut Vector3<f64>) {
        let cp = spec.collision_prevention_m;
        if cp <= 0.0 {
            return;
        }
        let needed = |closing: f64, room: f64| closing * closing / (2.0 * room.max(1e-3));
        for o in seen {
            match self.facing(o, cp) {
                Facing::Wall { u, gap } => {
                    let closing = (self.velocity - o.velocity).dot(&u);
                    let acc = spec.acc_hor_max_m_s2;
                    let want = needed(closing, Self::usable(gap, closing, acc, spec));
                    let push = self.gust_push(spec, &u);
                    // Inside the clearance it holds against any gust, or
                    // the push would creep it in below the braking
                    // threshold.
                    let creeping = push > 0.0 && gap <= 0.0;
                    if closing > 0.0 && (want >= 0.25 * (acc - push) || creeping) {
                        // Only when a gust pushes: adding a zero could
                        // turn a -0.0 into a +0.0, and calm flights stay
                        // bit for bit what they were.
                        let hold = if push > 0.0 { want + push } else { want };
                        let along = a.dot(&u);
                        if along > -hold {
                            *a -= u * (along + hold);
                        }
                    }
                }
                Facing::Roof { over: true, gap } if self.velocity.z < 0.0 => {
                    let acc = spec.acc_up_max_m_s2;
                    let sink = -self.velocity.z;
                    let want = needed(sink, Self::usable(gap, sink, acc, spec));
                    if want >= 0.25 * acc {
                        a.z = a.z.max(want);
                    }
                }
                Facing::Roof { .. } => {}
            }
        }
    }

    /// The acceleration the controller asks for toward `sp` (before the
    /// jerk limit), in the mean wind `mean_wind` (`spec.wind.mean()`).
    fn acceleration_setpoint(
        &self,
        spec: &MulticopterSpec,
        sp: &Target,
        seen: &[Seen],
        mean_wind: Vector3<f64>,
    ) -> Vector3<f64> {
        let e = sp.position - self.estimate();
        let mut v_sp = Vector3::new(
            spec.xy_p * e.x + sp.velocity.x,
            spec.xy_p * e.y + sp.velocity.y,
            spec.z_p * e.z + sp.velocity.z,
        );
        // No faster than it can stop by the setpoint at half its
        // acceleration limit (the other half is the jerk limit's margin),
        // unless the feed-forward asks for more: then the setpoint moves on.
        let brake = |e: f64, acc: f64| (acc * e.abs()).sqrt();
        let xy_cap = brake(e.xy().norm(), spec.acc_hor_max_m_s2).max(sp.velocity.xy().norm());
        cap_xy(&mut v_sp, spec.xy_vel_max_m_s.min(xy_cap));
        let (down, up) = (spec.acc_down_max_m_s2, spec.acc_up_max_m_s2);
        let z_cap = brake(e.z, if e.z > 0.0 { down } else { up }).max(sp.velocity.z.abs());
        v_sp.z = v_sp.z.clamp(
            -spec.z_vel_max_dn_m_s.min(z_cap),
            spec.z_vel_max_up_m_s.min(z_cap),
        );
        self.prevent_collisions(spec, seen, &mut v_sp);

        let dv = v_sp - self.velocity;
        let j = spec.jerk_max_m_s3;
        let dv_xy = dv.xy().norm();
        let mut a = Vector3::zeros();
        if dv_xy > 0.0 {
            let mag = (spec.xy_vel_p * dv_xy).min((2.0 * j * dv_xy).sqrt());
            a.x = dv.x / dv_xy * mag;
            a.y = dv.y / dv_xy * mag;
        }
        let mag_z = (spec.z_vel_p * dv.z.abs()).min((2.0 * j * dv.z.abs()).sqrt());
        a.z = mag_z.copysign(dv.z);
        // Thrust against the drag at this speed and the mean wind: what
        // PX4's velocity integrator settles to in a steady wind (the
        // integrator itself, and so the gusts, are not modelled).
        a += spec.drag_per_s * self.velocity;
        // Only in wind, for the same reason as below.
        if mean_wind != Vector3::zeros() {
            a -= spec.drag_per_s * mean_wind;
        }
        // Only when there is one: adding a zero could turn a -0.0 into a
        // +0.0, and every move's flight stays bit for bit what it was.
        if sp.acceleration != Vector3::zeros() {
            a += sp.acceleration;
        }
        self.brake_for(spec, seen, &mut a);
        cap_xy(&mut a, spec.acc_hor_max_m_s2);
        a.z = a.z.clamp(-spec.acc_down_max_m_s2, spec.acc_up_max_m_s2);
        a
    }

    /// One physics step of `dt` seconds toward `sp`, among the buildings
    /// collision prevention knows (`seen`).
    pub fn advance(
        &mut self,
        spec: &MulticopterSpec,
        sp: &Target,
        seen: &[Seen],
        dt: f64,
        rng: &mut Rng,
    ) {
        let mean_wind = spec.wind.mean();
        let a_sp = self.acceleration_setpoint(spec, sp, seen, mean_wind);
        let change = a_sp - self.acceleration;
        let most = spec.jerk_max_m_s3 * dt;
        let n = change.norm();
        self.acceleration += if n > most {
            change * (most / n)
        } else {
            change
        };
        if spec.wind.gust_m_s > 0.0 {
            let (std, tau) = (spec.wind.gust_m_s, spec.wind.gust_tau_s);
            self.gust.x = markov(self.gust.x, std, dt, tau, rng);
            self.gust.y = markov(self.gust.y, std, dt, tau, rng);
        }
        let wind = mean_wind + self.gust;
        let a = self.acceleration - spec.drag_per_s * (self.velocity - wind);
        // Semi-implicit Euler: the new velocity moves the position.
        self.velocity += a * dt;
        self.position += self.velocity * dt;
    }

    /// The estimate's error one decision later.
    pub fn drift_estimate(&mut self, spec: &MulticopterSpec, rng: &mut Rng) {
        if spec.position_noise_m > 0.0 {
            for i in 0..3 {
                self.estimate_error[i] = markov(
                    self.estimate_error[i],
                    spec.position_noise_m,
                    spec.tick_s(),
                    POSITION_NOISE_TAU_S,
                    rng,
                );
            }
        }
    }

    /// Roll and pitch (radians, PX4's convention: roll right, pitch nose
    /// up, facing north) that tilt the thrust to the commanded acceleration.
    pub fn roll_pitch(&self) -> (f64, f64) {
        let up = GRAVITY_M_S2 + self.acceleration.z;
        let roll = self.acceleration.x.atan2(up);
        let pitch = -self.acceleration.y.atan2(up);
        (roll, pitch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fly(spec: &MulticopterSpec, body: &mut Body, sp: &Target, seconds: f64) -> f64 {
        let dt = 1.0 / f64::from(spec.physics_hz);
        let mut rng = Rng::new(1);
        let mut top = 0.0f64;
        for _ in 0..(seconds / dt).round() as u32 {
            body.advance(spec, sp, &[], dt, &mut rng);
            top = top.max(body.velocity.xy().norm());
        }
        top
    }

    #[test]
    fn a_far_setpoint_is_flown_at_the_speed_limit_and_reached_without_overshoot() {
        let spec = MulticopterSpec::default();
        let mut rng = Rng::new(0);
        let mut b = Body::at_rest(Vector3::new(0.0, 0.0, 20.0), &spec, &mut rng);
        let sp = Target {
            position: Vector3::new(0.0, 200.0, 20.0),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        };
        let top = fly(&spec, &mut b, &sp, 40.0);
        assert!(top > 0.99 * spec.xy_vel_max_m_s, "top speed {top}");
        assert!(top <= spec.xy_vel_max_m_s * (1.0 + 1e-9), "top speed {top}");
        assert!((b.position.y - 200.0).abs() < 0.05, "{:?}", b.position);
        assert!(b.position.y <= 200.0 + 0.05, "overshoot {:?}", b.position);
    }

    #[test]
    fn acceleration_and_jerk_stay_within_their_limits() {
        let spec = MulticopterSpec::default();
        let mut rng = Rng::new(0);
        let mut b = Body::at_rest(Vector3::new(0.0, 0.0, 20.0), &spec, &mut rng);
        let dt = 1.0 / f64::from(spec.physics_hz);
        let sp = Target {
            position: Vector3::new(50.0, -30.0, 35.0),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        };
        let mut prev = b.acceleration;
        for _ in 0..5_000 {
            b.advance(&spec, &sp, &[], dt, &mut rng);
            let jerk = (b.acceleration - prev).norm() / dt;
            assert!(jerk <= spec.jerk_max_m_s3 * (1.0 + 1e-9), "jerk {jerk}");
            assert!(b.acceleration.xy().norm() <= spec.acc_hor_max_m_s2 + 1e-9);
            assert!(
                b.velocity.z <= spec.z_vel_max_up_m_s + 1e-6,
                "{:?}",
                b.velocity
            );
            prev = b.acceleration;
        }
        assert!((b.position - sp.position).norm() < 0.05, "{:?}", b.position);
    }

    /// Where a vehicle told to hold `here` for a minute ends, from `here`,
    /// with its gust held at `gust` (a spread of zero never redraws it).
    fn hover_offset(spec: &MulticopterSpec, gust: Vector3<f64>) -> Vector3<f64> {
        let mut rng = Rng::new(0);
        let here = Vector3::new(50.0, 50.0, 20.0);
        let mut b = Body::at_rest(here, spec, &mut rng);
        b.gust = gust;
        let sp = Target {
            position: here,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        };
        fly(spec, &mut b, &sp, 60.0);
        b.position - here
    }

    #[test]
    fn a_steady_wind_is_held_against_as_px4_s_integrator_would() {
        let spec = MulticopterSpec {
            wind: WindSpec {
                mean_m_s: 5.0,
                from_deg: 270.0,
                ..WindSpec::CALM
            },
            ..MulticopterSpec::default()
        };
        // Without the mean wind's feed-forward it would hover downwind by
        // k |w| / (P_v P).
        let offset = hover_offset(&spec, Vector3::zeros());
        assert!(offset.norm() < 1e-3, "{offset:?}");
    }

    #[test]
    fn a_gust_the_controller_does_not_cancel_leaves_the_documented_hover_offset() {
        let spec = MulticopterSpec::default();
        let offset = hover_offset(&spec, Vector3::new(2.0, 0.0, 0.0));
        let expected = spec.drag_per_s * 2.0 / (spec.xy_p * spec.xy_vel_p);
        // Blown east, by the offset in the module docs.
        assert!(
            (offset.x - expected).abs() < 0.01,
            "{offset:?} vs {expected}"
        );
        assert!(offset.y.abs() < 1e-6 && offset.z.abs() < 1e-6, "{offset:?}");
    }

    #[test]
    fn a_gust_toward_a_wall_never_creeps_the_vehicle_into_it() {
        // A gust that holds (its spread is zero) blows toward the tower;
        // the vehicle is told to hold where it is every quarter second, as
        // a move's setpoint starts from the estimate. The push is below
        // the braking threshold at a creep, so without the hold inside
        // the clearance it drifts into the wall within a minute.
        let spec = MulticopterSpec::default();
        let dt = 1.0 / f64::from(spec.physics_hz);
        let tower = Seen {
            cylinder: Cylinder::new(0.0, 100.0, 5.0, 60.0),
            velocity: Vector3::zeros(),
        };
        let wall = 95.0;
        for gust in [2.0, 4.0, 6.0] {
            let mut rng = Rng::new(0);
            let mut b = Body::at_rest(Vector3::new(0.0, wall - 2.0, 20.0), &spec, &mut rng);
            b.gust = Vector3::new(0.0, gust, 0.0);
            let mut nearest = f64::INFINITY;
            for _ in 0..4 * 120 {
                let sp = Target {
                    position: b.position,
                    velocity: Vector3::zeros(),
                    acceleration: Vector3::zeros(),
                };
                for _ in 0..spec.physics_hz / 4 {
                    b.advance(&spec, &sp, &[tower], dt, &mut rng);
                    nearest = nearest.min(wall - b.position.y);
                }
            }
            assert!(nearest > 0.0, "a {gust} m/s gust: {:?}", b.position);
        }
    }

    #[test]
    fn collision_prevention_stops_short_of_a_building_at_full_speed() {
        let spec = MulticopterSpec::default();
        let mut rng = Rng::new(0);
        let mut b = Body::at_rest(Vector3::new(0.0, 0.0, 20.0), &spec, &mut rng);
        let tower = Seen {
            cylinder: Cylinder::new(0.0, 100.0, 5.0, 60.0),
            velocity: Vector3::zeros(),
        };
        // Asked to fly through it, flat out (a feed-forward every tick).
        let sp = Target {
            position: Vector3::new(0.0, 200.0, 20.0),
            velocity: Vector3::new(0.0, 20.0, 0.0),
            acceleration: Vector3::zeros(),
        };
        let dt = 1.0 / f64::from(spec.physics_hz);
        let mut top = 0.0f64;
        for _ in 0..(30.0 / dt) as u32 {
            b.advance(&spec, &sp, &[tower], dt, &mut rng);
            top = top.max(b.velocity.y);
        }
        let wall = 100.0 - 5.0;
        assert!(top > 11.0, "it flew fast first: {top}");
        assert!(b.position.y < wall, "{:?}", b.position);
        assert!(
            b.position.y > wall - 2.0 * spec.collision_prevention_m,
            "{:?}",
            b.position
        );
    }

    #[test]
    fn tilt_follows_the_acceleration() {
        let spec = MulticopterSpec::default();
        let mut rng = Rng::new(0);
        let mut b = Body::at_rest(Vector3::zeros(), &spec, &mut rng);
        b.acceleration = Vector3::new(GRAVITY_M_S2, 0.0, 0.0);
        let (roll, pitch) = b.roll_pitch();
        assert!((roll - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(pitch, 0.0);
        b.acceleration = Vector3::new(0.0, 1.0, 0.0);
        assert!(
            b.roll_pitch().1 < 0.0,
            "accelerating north pitches nose down"
        );
    }
}
