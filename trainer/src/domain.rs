//! The flying world's domain randomisation: each training episode flies
//! the scenario's city with dynamics of its own, drawn from ranges, or the
//! paper's hop.
//!
//! A policy trained in one fixed multicopter learns that multicopter: its
//! decision rate, its wind, its camera's latency. The ranges here
//! (`[domain]` in a training config) make each episode's different, so
//! that the network learns what a flying vehicle has in common and reads
//! the rest from its own motion (observation contract v2). A share of the
//! episodes flies the hop, so that the paper's rows, which are flown
//! there, hold.
//!
//! The draw is the episode seed's alone (`derive_seed(seed, STREAM)`), so
//! a run stays repeatable bit for bit; the city (and, for a fleet, the
//! vehicle) is the scenario's draw, as without a domain.

use serde::{Deserialize, Serialize};
use world::dynamics::{Dynamics, MulticopterSpec, WindSpec};
use world::rng::{derive_seed, Rng};

/// The seed stream of an episode's dynamics (the world's own are 1 to 5).
const STREAM: u64 = 0xD0;

/// `[domain]`: the share of hop episodes, and the ranges each flying
/// episode draws its multicopter from, uniform in `[lo, hi]` (integers:
/// each value equally likely). Every other setting is PX4's default
/// (`MulticopterSpec::default`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Share of the episodes flown as the paper's discrete hop, 0 to 1.
    pub hop_fraction: f64,
    /// Decision period, milliseconds (4-20 Hz is `[50, 250]`). A period
    /// in which the episode's move would be faster than the drawn speed
    /// limit is raised to the shortest that is not
    /// (`MulticopterSpec::least_tick_ms`, all of the limit): a 2 m move at
    /// 20 Hz would ask 40 m/s. Training goes up to the limit, as a vehicle
    /// flown near it does (1 m moves at 10 Hz are 10 m/s of PX4's 12);
    /// the bench and the demo fly at two thirds of it.
    pub tick_ms: [u32; 2],
    /// Horizontal speed limit, m/s (PX4 `MPC_XY_VEL_MAX`).
    pub xy_vel_max_m_s: [f64; 2],
    /// Mean wind, m/s, from a direction drawn uniformly.
    pub wind_m_s: [f64; 2],
    /// Gusts' standard deviation, m/s.
    pub gust_m_s: [f64; 2],
    /// Position estimate's error on each axis, metres.
    pub position_noise_m: [f64; 2],
    /// Decisions between what the camera sees and its report.
    pub camera_latency_ticks: [u32; 2],
}

impl Domain {
    /// Checks every range; the message names the field.
    pub fn validate(&self) -> anyhow::Result<()> {
        use anyhow::ensure;
        ensure!(
            (0.0..=1.0).contains(&self.hop_fraction),
            "config domain.hop_fraction must be in 0..=1, not {}",
            self.hop_fraction
        );
        let ordered = |name: &str, [lo, hi]: [f64; 2], min: f64, max: f64| {
            ensure!(
                lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max,
                "config domain.{name} must be [lo, hi] with {min} <= lo <= hi <= {max}, not [{lo}, {hi}]"
            );
            Ok(())
        };
        let [t0, t1] = self.tick_ms;
        ordered("tick_ms", [f64::from(t0), f64::from(t1)], 10.0, 10_000.0)?;
        ordered("xy_vel_max_m_s", self.xy_vel_max_m_s, 0.1, 100.0)?;
        ordered("wind_m_s", self.wind_m_s, 0.0, 30.0)?;
        ordered("gust_m_s", self.gust_m_s, 0.0, 30.0)?;
        ordered("position_noise_m", self.position_noise_m, 0.0, 10.0)?;
        let [c0, c1] = self.camera_latency_ticks;
        ordered(
            "camera_latency_ticks",
            [f64::from(c0), f64::from(c1)],
            0.0,
            16.0,
        )?;
        Ok(())
    }

    /// How episode `seed` flies a vehicle whose move is `step_m`.
    pub fn draw(&self, seed: u64, step_m: f64) -> Dynamics {
        let mut rng = Rng::new(derive_seed(seed, STREAM));
        let int = |rng: &mut Rng, [lo, hi]: [u32; 2]| lo + rng.below(u64::from(hi - lo) + 1) as u32;
        // Every draw is made whatever the branch, so that the hop share
        // changes no flying episode's multicopter.
        let hop = rng.next_f64() < self.hop_fraction;
        let tick_ms = int(&mut rng, self.tick_ms);
        let xy_vel_max_m_s = rng.range_f64(self.xy_vel_max_m_s[0], self.xy_vel_max_m_s[1]);
        let wind = WindSpec {
            mean_m_s: rng.range_f64(self.wind_m_s[0], self.wind_m_s[1]),
            from_deg: rng.range_f64(0.0, 360.0),
            gust_m_s: rng.range_f64(self.gust_m_s[0], self.gust_m_s[1]),
            ..WindSpec::CALM
        };
        let position_noise_m = rng.range_f64(self.position_noise_m[0], self.position_noise_m[1]);
        let camera_latency_ticks = int(&mut rng, self.camera_latency_ticks);
        if hop {
            return Dynamics::Discrete;
        }
        let mut m = MulticopterSpec {
            xy_vel_max_m_s,
            wind,
            position_noise_m,
            camera_latency_ticks,
            ..MulticopterSpec::default()
        };
        m.tick_ms = tick_ms.max(m.least_tick_ms(step_m, 1.0));
        Dynamics::Multicopter(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn domain() -> Domain {
        Domain {
            hop_fraction: 0.25,
            tick_ms: [50, 250],
            xy_vel_max_m_s: [8.0, 14.0],
            wind_m_s: [0.0, 6.0],
            gust_m_s: [0.0, 2.0],
            position_noise_m: [0.0, 0.3],
            camera_latency_ticks: [0, 2],
        }
    }

    #[test]
    fn draws_are_the_seeds_and_every_flying_move_is_flyable() {
        let d = domain();
        d.validate().unwrap();
        let (mut hops, mut fast) = (0, 0);
        for seed in 0..400 {
            assert_eq!(d.draw(seed, 1.0), d.draw(seed, 1.0), "seed {seed}");
            match d.draw(seed, 1.0) {
                Dynamics::Discrete => hops += 1,
                Dynamics::Multicopter(m) => {
                    let least = m.least_tick_ms(1.0, 1.0);
                    assert!((50..=250).contains(&m.tick_ms) || m.tick_ms == least);
                    assert!(
                        1.0 / m.tick_s() <= m.xy_vel_max_m_s + 1e-9,
                        "within the limit"
                    );
                    fast += usize::from(m.tick_ms < 100);
                    assert!(m.camera_latency_ticks <= 2 && m.wind.mean_m_s <= 6.0);
                }
                other => panic!("{other:?}"),
            }
        }
        assert!((70..130).contains(&hops), "{hops} of 400 hop");
        assert!(fast > 0, "a 1 m move flies above 10 Hz");
        // A 2 m move is never asked faster than its limit allows.
        for seed in 0..100 {
            if let Dynamics::Multicopter(m) = d.draw(seed, 2.0) {
                assert!(m.tick_ms >= m.least_tick_ms(2.0, 1.0));
            }
        }
    }

    #[test]
    fn a_range_out_of_order_is_refused_by_name() {
        let mut d = domain();
        d.wind_m_s = [3.0, 1.0];
        let e = d.validate().unwrap_err().to_string();
        assert!(e.contains("domain.wind_m_s"), "{e}");
        d = domain();
        d.hop_fraction = 1.5;
        assert!(d
            .validate()
            .unwrap_err()
            .to_string()
            .contains("hop_fraction"));
    }
}
