//! The optional `[dynamics]` table: its TOML form and its checks into a
//! [`Dynamics`]. Every setting but `model` may be left out and defaults to
//! [`MulticopterSpec::default`]; the discrete model takes none.

use serde::Deserialize;

use super::validate::Validator;
use crate::dynamics::{Dynamics, MulticopterSpec, WindSpec};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
enum RawModel {
    Discrete,
    Multicopter,
}

/// `[dynamics]`: every field but `model` optional, defaulting to
/// [`MulticopterSpec::default`].
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDynamics {
    model: RawModel,
    tick_ms: Option<u32>,
    physics_hz: Option<u32>,
    xy_vel_max_m_s: Option<f64>,
    z_vel_max_up_m_s: Option<f64>,
    z_vel_max_dn_m_s: Option<f64>,
    acc_hor_max_m_s2: Option<f64>,
    acc_up_max_m_s2: Option<f64>,
    acc_down_max_m_s2: Option<f64>,
    jerk_max_m_s3: Option<f64>,
    xy_p: Option<f64>,
    z_p: Option<f64>,
    xy_vel_p: Option<f64>,
    z_vel_p: Option<f64>,
    drag_per_s: Option<f64>,
    wind_m_s: Option<f64>,
    wind_from_deg: Option<f64>,
    gust_m_s: Option<f64>,
    gust_tau_s: Option<f64>,
    position_noise_m: Option<f64>,
    camera_latency_ticks: Option<u32>,
    collision_prevention_m: Option<f64>,
}

impl RawDynamics {
    /// The dynamics, checked into `v`.
    pub(super) fn validate(&self, v: &mut Validator<'_>, side: f64) -> Dynamics {
        let d = MulticopterSpec::default();
        let reals = [
            (
                self.xy_vel_max_m_s,
                d.xy_vel_max_m_s,
                "xy_vel_max_m_s",
                0.1,
                100.0,
            ),
            (
                self.z_vel_max_up_m_s,
                d.z_vel_max_up_m_s,
                "z_vel_max_up_m_s",
                0.1,
                100.0,
            ),
            (
                self.z_vel_max_dn_m_s,
                d.z_vel_max_dn_m_s,
                "z_vel_max_dn_m_s",
                0.1,
                100.0,
            ),
            (
                self.acc_hor_max_m_s2,
                d.acc_hor_max_m_s2,
                "acc_hor_max_m_s2",
                0.1,
                100.0,
            ),
            (
                self.acc_up_max_m_s2,
                d.acc_up_max_m_s2,
                "acc_up_max_m_s2",
                0.1,
                100.0,
            ),
            (
                self.acc_down_max_m_s2,
                d.acc_down_max_m_s2,
                "acc_down_max_m_s2",
                0.1,
                100.0,
            ),
            (
                self.jerk_max_m_s3,
                d.jerk_max_m_s3,
                "jerk_max_m_s3",
                0.1,
                1000.0,
            ),
            (self.xy_p, d.xy_p, "xy_p", 0.01, 100.0),
            (self.z_p, d.z_p, "z_p", 0.01, 100.0),
            (self.xy_vel_p, d.xy_vel_p, "xy_vel_p", 0.01, 100.0),
            (self.z_vel_p, d.z_vel_p, "z_vel_p", 0.01, 100.0),
            (self.drag_per_s, d.drag_per_s, "drag_per_s", 0.0, 10.0),
            (self.wind_m_s, d.wind.mean_m_s, "wind_m_s", 0.0, 50.0),
            (
                self.wind_from_deg,
                d.wind.from_deg,
                "wind_from_deg",
                0.0,
                360.0,
            ),
            (self.gust_m_s, d.wind.gust_m_s, "gust_m_s", 0.0, 20.0),
            (
                self.gust_tau_s,
                d.wind.gust_tau_s,
                "gust_tau_s",
                0.1,
                1000.0,
            ),
            (
                self.position_noise_m,
                d.position_noise_m,
                "position_noise_m",
                0.0,
                side,
            ),
            (
                self.collision_prevention_m,
                d.collision_prevention_m,
                "collision_prevention_m",
                0.0,
                side,
            ),
        ]
        .map(|(given, default, field, lo, hi)| {
            let value = given.unwrap_or(default);
            v.range(value, lo, hi, &format!("dynamics.{field}"));
            (given.is_some(), value)
        });
        let tick_ms = self.tick_ms.unwrap_or(d.tick_ms);
        let physics_hz = self.physics_hz.unwrap_or(d.physics_hz);
        let latency = self.camera_latency_ticks.unwrap_or(d.camera_latency_ticks);
        v.check((10..=10_000).contains(&tick_ms), "dynamics.tick_ms", || {
            format!("{tick_ms} is out of range [10, 10000]")
        });
        v.check(
            (10..=2_000).contains(&physics_hz),
            "dynamics.physics_hz",
            || format!("{physics_hz} is out of range [10, 2000]"),
        );
        v.check(latency <= 100, "dynamics.camera_latency_ticks", || {
            format!("{latency} is out of range [0, 100]")
        });
        if self.model == RawModel::Discrete {
            let tuned = reals.iter().any(|(given, _)| *given)
                || self.tick_ms.is_some()
                || self.physics_hz.is_some()
                || self.camera_latency_ticks.is_some();
            v.check(!tuned, "dynamics.model", || {
                "the discrete model has no settings: give `model = \"multicopter\"` or drop them"
                    .into()
            });
            return Dynamics::Discrete;
        }
        let [xy_vel_max_m_s, z_vel_max_up_m_s, z_vel_max_dn_m_s, acc_hor_max_m_s2, acc_up_max_m_s2, acc_down_max_m_s2, jerk_max_m_s3, xy_p, z_p, xy_vel_p, z_vel_p, drag_per_s, wind_m_s, wind_from_deg, gust_m_s, gust_tau_s, position_noise_m, collision_prevention_m] =
            reals.map(|(_, value)| value);
        Dynamics::Multicopter(MulticopterSpec {
            tick_ms,
            physics_hz,
            xy_vel_max_m_s,
            z_vel_max_up_m_s,
            z_vel_max_dn_m_s,
            acc_hor_max_m_s2,
            acc_up_max_m_s2,
            acc_down_max_m_s2,
            jerk_max_m_s3,
            xy_p,
            z_p,
            xy_vel_p,
            z_vel_p,
            drag_per_s,
            wind: WindSpec {
                mean_m_s: wind_m_s,
                from_deg: wind_from_deg,
                gust_m_s,
                gust_tau_s,
            },
            position_noise_m,
            camera_latency_ticks: latency,
            collision_prevention_m,
        })
    }
}
