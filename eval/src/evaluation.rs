//! One evaluation: a policy flown on a scenario's episodes, and the table
//! and JSON `tfdqn eval` prints and writes (`tfdqn.evaluate` in Python
//! returns the same JSON).

use serde_json::json;
use world::metrics::{EpisodeMetrics, Stat, Summary};
use world::Scenario;

use crate::policies;

/// The outcome of one evaluation.
pub struct Evaluation {
    /// The scenario.
    pub scenario: Scenario,
    /// The policy's name.
    pub policy: String,
    /// Per-episode metrics.
    pub episodes: Vec<EpisodeMetrics>,
    /// The seed.
    pub seed: u64,
    /// Whether a blob flew with the runtime's lost-target sweep; `None` for
    /// the baselines, which have no such switch.
    pub sweep: Option<bool>,
    /// How a blob searched for a lost target; `None` for the baselines.
    pub search: Option<perception::Search>,
    /// A blob's export gate as recorded in it; `None` for the baselines.
    pub export_gate: Option<runtime::format::Gate>,
    /// How a blob's training envelope fits the scenario; `None` for the baselines.
    pub envelope: Option<policies::EnvelopeCheck>,
    /// The belief planner's budget per decision; `None` for other policies.
    pub planner: Option<perception::PlannerConfig>,
    /// What sensed the target.
    pub sensor: policies::Sensor,
}

/// Flies `policy_arg` (a baseline's name or a `.tfdqn` path) on `episodes`
/// episodes of `scenario` from `seed`, as `flight` says (a blob's search,
/// the planner's budget), a blob outside the vehicle it was trained for if
/// `force`, on `jobs` threads (the results do not depend on it).
/// `progress(k)` hears of each episode flown.
#[allow(clippy::too_many_arguments, reason = "one per `eval` flag")]
pub fn evaluate_with(
    scenario: Scenario,
    policy_arg: &str,
    episodes: u64,
    seed: u64,
    flight: policies::Flight,
    force: bool,
    jobs: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> anyhow::Result<Evaluation> {
    anyhow::ensure!(episodes > 0, "--episodes must be at least 1");
    let search = flight.search;
    // The oracle plans the hop: under a multicopter its ceiling is the hop
    // that bounds the multicopter, flown on the same episodes.
    let scenario = match scenario.dynamics.hop_bound() {
        Some(bound) if policy_arg == "oracle" => Scenario {
            dynamics: bound,
            ..scenario
        },
        _ => scenario,
    };
    let mut flown_search = None;
    let (source, export_gate, envelope) = if policies::is_blob(policy_arg) {
        let blob = policies::read_blob(policy_arg)?;
        let gate = blob.blob().metadata().gate;
        flown_search = Some(search.flown_by(blob.blob()));
        let (_, envelope) = policies::blob_policy(&blob, &scenario, search, force)?;
        (
            policies::PolicySource::blob(blob, search),
            Some(gate),
            Some(envelope),
        )
    } else {
        let source = policies::PolicySource::from_arg(policy_arg, &scenario, seed, flight)?;
        (source, None, None)
    };
    let name = source.make().name();
    let sensor = flight.sensor;
    let eps = world::eval::evaluate_jobs_sensed(
        &scenario,
        &|| source.make(),
        &|| sensor.make(),
        episodes,
        seed,
        jobs,
        progress,
    );
    Ok(Evaluation {
        scenario,
        policy: name,
        episodes: eps,
        seed,
        sweep: policies::is_blob(policy_arg).then_some(search != perception::Search::Off),
        search: flown_search,
        export_gate,
        envelope,
        planner: (policy_arg == "belief").then_some(flight.planner),
        sensor,
    })
}

impl Evaluation {
    /// The summary over episodes.
    pub fn summary(&self) -> Summary {
        Summary::of(&self.episodes)
    }

    /// The JSON object `eval --json` writes.
    pub fn to_json(&self) -> serde_json::Value {
        let s = self.summary();
        let mut j = json!({
            "scenario": self.scenario.name,
            "scenario_source": self.scenario.source,
            "dynamics": self.scenario.dynamics.name(),
            "policy": self.policy,
            "episodes": s.episodes,
            "seed": self.seed,
            "sweep": self.sweep,
            "search": self.search.map(|s| format!("{s:?}").to_lowercase()),
            "envelope": self.envelope,
            "planner": self.planner,
            "export_gate": self.export_gate.map(|g| json!({
                "states": g.states,
                "agreement": g.agreement(),
                "min_agreement": f64::from(g.min_agreement_ppm) / 1e6,
                "passed": g.passed(),
            })),
            "t_max": self.scenario.t_max,
            "avg_distance": s.avg_distance_m.mean,
            "avg_distance_3d": s.avg_distance_3d_m.mean,
            "avg_altitude": s.avg_altitude_m.mean,
            "altitude_quarters": s.altitude_quarters.map(|q| q.mean),
            "avg_visible_steps": s.visible_steps.mean,
            "avg_reward": s.reward.mean,
            "avg_reward_per_tick": s.reward_per_tick.mean,
            "collision_episodes": s.collision_episodes,
            "avg_occluded_steps": s.occluded_steps.mean,
            "avg_hidden_steps": s.hidden_steps.mean,
            "avg_longest_loss": s.longest_loss.mean,
            "avg_lost_steps": {
                "roof": s.lost_roof.mean,
                "collision": s.lost_collision.mean,
                "blocked": s.lost_blocked.mean,
                "left_footprint": s.lost_left_footprint.mean,
            },
            "avg_first_sight": s.first_sight.mean,
            "avg_shield_interventions": s.shield_interventions.mean,
            "avg_shield_collision_blocks": s.shield_collision_blocks.mean,
            "avg_shield_static_blocks": s.shield_static_blocks.mean,
            "avg_shield_moving_blocks": s.shield_moving_blocks.mean,
            "avg_shield_altitude_masks": s.shield_altitude_masks.mean,
            "avg_shield_arena_masks": s.shield_arena_masks.mean,
            "avg_shield_forced": s.shield_forced.mean,
            "ci95": {
                "avg_distance": s.avg_distance_m.ci95,
                "avg_visible_steps": s.visible_steps.ci95,
                "avg_reward": s.reward.ci95,
                "avg_occluded_steps": s.occluded_steps.ci95,
                "avg_hidden_steps": s.hidden_steps.ci95,
                "avg_longest_loss": s.longest_loss.ci95,
            },
            "stats": {
                "avg_distance": s.avg_distance_m,
                "avg_distance_3d": s.avg_distance_3d_m,
                "avg_altitude": s.avg_altitude_m,
                "altitude_quarters": s.altitude_quarters,
                "visible_steps": s.visible_steps,
                "reward": s.reward,
                "reward_per_tick": s.reward_per_tick,
            },
            // Means hide how a policy fails: one lost target costs hundreds of steps.
            "per_episode": {
                "visible_steps": self.episodes.iter().map(|e| e.visible_steps).collect::<Vec<_>>(),
                "longest_loss": self.episodes.iter().map(|e| e.longest_loss).collect::<Vec<_>>(),
                "lost_steps": self.episodes.iter().map(|e| e.lost).collect::<Vec<_>>(),
                "collided": self.episodes.iter().map(|e| e.collision_steps > 0).collect::<Vec<_>>(),
                "reward_per_tick": self.episodes.iter().map(|e| e.reward_per_tick).collect::<Vec<_>>(),
            },
        });
        if let Some(drawn) = self.drawn() {
            j["per_episode"]["drawn"] = drawn;
        }
        if let world::dynamics::Dynamics::HopBound(m) = &self.scenario.dynamics {
            j["hop_bound_step_m"] = json!(m.hop_bound_step_m());
        }
        // Only a camera's run says so: every earlier result is the truth's.
        if let policies::Sensor::Camera { traffic, .. } = self.sensor {
            j["sensor"] = json!("camera");
            j["traffic"] = json!(traffic.unwrap_or(self.scenario.camera.traffic));
        }
        j
    }

    /// For a scenario family, the values each episode drew, one list per
    /// field (`"arena.side_m": [...]`, in episode order), and for a family
    /// of vehicles the vehicle each flew (`"vehicle": ["paper", ...]`).
    fn drawn(&self) -> Option<serde_json::Value> {
        let family = self.scenario.family.as_ref()?;
        let (draws, vehicles): (Vec<_>, Vec<_>) = (0..self.episodes.len() as u64)
            .map(|k| family.draw_all(world::eval::eval_episode_seed(self.seed, k)))
            .unzip();
        let mut columns: serde_json::Map<String, serde_json::Value> = family
            .ranges()
            .iter()
            .enumerate()
            .map(|(i, (field, _))| {
                let column: Vec<serde_json::Value> = draws
                    .iter()
                    .map(|d| match field.is_integer() {
                        true => json!(d[i].1 as u64),
                        false => json!(d[i].1),
                    })
                    .collect();
                (field.path(), serde_json::Value::Array(column))
            })
            .collect();
        let names = family.vehicle_names();
        if !names.is_empty() {
            let flown: Vec<&str> = vehicles.iter().flatten().map(|&i| names[i]).collect();
            columns.insert("vehicle".to_string(), json!(flown));
        }
        Some(serde_json::Value::Object(columns))
    }

    /// The table `eval` prints.
    pub fn table(&self) -> String {
        let s = self.summary();
        let row = |name: &str, st: &Stat, unit: &str| {
            format!("  {name:<22} {:>10.2} ± {:<8.2} {unit}\n", st.mean, st.ci95)
        };
        let mut out = format!(
            "{} on {} — {} episodes, seed {}, t_max {}\n",
            self.policy, self.scenario.name, s.episodes, self.seed, self.scenario.t_max
        );
        if let world::dynamics::Dynamics::HopBound(m) = &self.scenario.dynamics {
            out += &format!(
                "  (the multicopter's ceiling: the hop that bounds it, {:.2} m moves and a hold, \
                 flown by the oracle on the same episodes; docs/dynamics.md)\n",
                m.hop_bound_step_m()
            );
        }
        out += &row(
            "visible steps",
            &s.visible_steps,
            &format!("of {}", self.scenario.t_max),
        );
        out += &row("avg distance", &s.avg_distance_m, "m");
        out += &row("avg 3D distance", &s.avg_distance_3d_m, "m");
        out += &row("avg altitude", &s.avg_altitude_m, "m");
        let q = s.altitude_quarters.map(|q| 100.0 * q.mean);
        out += &format!(
            "  {:<22} {:>4.0} {:>4.0} {:>4.0} {:>4.0}  % of steps, lowest quarter of the band first\n",
            "altitude quarters", q[0], q[1], q[2], q[3]
        );
        out += &row("reward", &s.reward, "");
        out += &row("reward per tick", &s.reward_per_tick, "");
        out += &row("occluded steps", &s.occluded_steps, "");
        out += &row("  target under a roof", &s.hidden_steps, "");
        // Every step without sight, by how its loss began.
        out += "  lost steps, in losses that began\n";
        out += &row("  under a roof", &s.lost_roof, "");
        out += &row("  behind a building", &s.lost_blocked, "");
        out += &row("  out of the footprint", &s.lost_left_footprint, "");
        if s.lost_collision.mean > 0.0 {
            out += &row("  in a building", &s.lost_collision, "");
        }
        out += &row("longest loss", &s.longest_loss, "steps");
        out += &row("first sight", &s.first_sight, "step");
        if s.shield_interventions.mean > 0.0 {
            out += &row("shield interventions", &s.shield_interventions, "");
            out += &row("  into a building", &s.shield_collision_blocks, "");
            out += &row("    of them moving", &s.shield_moving_blocks, "");
            out += &row("  out of the band", &s.shield_altitude_masks, "");
            out += &row("  out of the arena", &s.shield_arena_masks, "");
            out += &row("  least bad flown", &s.shield_forced, "");
        }
        out += &format!(
            "  {:<22} {:>10} of {}\n",
            "collision episodes", s.collision_episodes, s.episodes
        );
        out
    }
}
