//! Turning a `--policy` argument into a policy.

use anyhow::{bail, Context};
use perception::{PlannerConfig, Search};
use runtime::PolicyBlob;
use world::policy::{Greedy, Lookahead, Oracle, Policy, RandomPolicy};
use world::Scenario;

/// The names `--policy` accepts besides a `.tfdqn` path.
pub const BASELINES: [&str; 5] = ["random", "greedy", "lookahead", "belief", "oracle"];

/// The folders, relative to the repository root, that hold its blobs, in
/// the order [`find_named_blob`] searches them: the shipped blobs (the table
/// in policies/README.md) at the top of `policies/`, and every other blob
/// (other training seeds, the paper's objective, the blob trained with
/// dynamics) under `policies/experiments/`, so that a newcomer sees only the
/// ones to fly. Their evaluations and export reports are data for the docs,
/// in `policies/measured/` and beside each experiment.
pub const BLOB_DIRS: [&str; 2] = ["policies", "policies/experiments"];

/// The path of the repository's blob `name` (`paper-n3` finds
/// `policies/paper-n3.tfdqn`), relative to the working directory: the first
/// of [`BLOB_DIRS`] that holds `name.tfdqn`, so a shipped blob wins over an
/// experiment of the same name. `None` when neither holds one.
pub fn find_named_blob(name: &str) -> Option<String> {
    find_named_blob_under(std::path::Path::new(""), name)
}

/// [`find_named_blob`] in the repository at `root`; the path returned is
/// still relative to `root`.
fn find_named_blob_under(root: &std::path::Path, name: &str) -> Option<String> {
    BLOB_DIRS
        .iter()
        .map(|dir| format!("{dir}/{name}.tfdqn"))
        .find(|path| root.join(path).exists())
}

/// Whether `arg` names a `.tfdqn` blob rather than a baseline.
pub fn is_blob(arg: &str) -> bool {
    arg.ends_with(".tfdqn")
}

/// Reads and validates the blob at `path`, warning loudly on standard error
/// if it failed its export gate: every command that flies a blob reads it here.
pub fn read_blob(path: &str) -> anyhow::Result<PolicyBlob> {
    let blob = PolicyBlob::read(std::path::Path::new(path))
        .with_context(|| format!("cannot load policy {path}"))?;
    if let Some(warning) = blob.gate_warning() {
        eprintln!("{warning}");
    }
    Ok(blob)
}

/// Checks, before a bench flies anything, that every `--policy` is a blob
/// that loads: a baseline is refused with `why_blobs_only`, and a blob that
/// cannot be read fails here rather than once per scenario.
pub fn require_blobs(policies: &[String], why_blobs_only: &str) -> anyhow::Result<()> {
    for policy in policies {
        anyhow::ensure!(
            is_blob(policy),
            "--policy {policy}: give a .tfdqn blob ({why_blobs_only})"
        );
        read_blob(policy)?;
    }
    Ok(())
}

/// `blob` flown by the runtime's agent on `scenario`, searching for a lost
/// target as `search` says, once its moves and its envelope fit the
/// scenario (see [`check_envelope`] for `force`).
pub fn blob_policy(
    blob: &PolicyBlob,
    scenario: &Scenario,
    search: Search,
    force: bool,
) -> anyhow::Result<(Box<dyn Policy>, EnvelopeCheck)> {
    let policy = perception::BlobPolicy::new(blob);
    let (blob_moves, scenario_moves) = (blob.blob().action_set().len(), scenario.uav.n_actions());
    if blob_moves != scenario_moves {
        bail!(
            "policy {} was made for {blob_moves} moves ({}), but scenario {} offers {scenario_moves}",
            blob.name(),
            blob.blob().action_set().name(),
            scenario.name
        );
    }
    let envelope = check_envelope(blob, scenario, force)?;
    Ok((Box::new(policy.with_search(search)), envelope))
}

/// How a blob's training envelope (`runtime::format::Envelope`) compares
/// with the scenario it is about to fly.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EnvelopeCheck {
    /// Hard mismatches (the vehicle differs) flown anyway under `--force`.
    pub forced: Vec<String>,
    /// Soft mismatches: the world is outside what the blob saw in training.
    pub out_of_envelope: Vec<String>,
}

/// Compares `blob`'s envelope with `scenario`. Every vehicle the scenario
/// flies (a family's `[[family.vehicles]]` each) must be one of the blob's
/// vehicles in every hard field (move length, height levels and range,
/// footprint shape, camera angle); one that is not is an error naming the
/// fields where it differs from the closest trained vehicle, with both
/// values, unless `force`, which turns it into a loud warning. A soft
/// mismatch (arena side, building count, target speeds outside the trained
/// ranges) is a warning. Both are returned for the JSON.
pub fn check_envelope(
    blob: &PolicyBlob,
    scenario: &Scenario,
    force: bool,
) -> anyhow::Result<EnvelopeCheck> {
    let e = blob.blob().metadata().envelope;
    let mut hard = Vec::new();
    for flown in scenario.vehicle_scenarios() {
        let which = match &flown.vehicle {
            Some(name) => format!("scenario {}'s vehicle {name:?}", scenario.name),
            None => format!("scenario {}", scenario.name),
        };
        let footprint = perception::scenario_footprint(&flown);
        let spec = perception::scenario_vehicle_spec(&flown);
        // No trained vehicle is this one: name the differences from the
        // closest (the runtime's rule, the one the firmware applies).
        hard.extend(
            e.closest(&spec, Some(footprint))
                .unwrap_or_default()
                .iter()
                .map(|m| {
                    format!(
                        "{}: trained for {}, {which} has {}",
                        m.field,
                        m.trained_text(),
                        m.vehicle_text()
                    )
                }),
        );
    }
    let mut check = EnvelopeCheck::default();
    if !hard.is_empty() {
        if !force {
            bail!(
                "policy {} was trained for another vehicle: {} (pass --force to fly it anyway)",
                blob.name(),
                hard.join("; ")
            );
        }
        eprintln!(
            "!!! --force: flying {} outside the vehicle it was trained for: {} !!!",
            blob.name(),
            hard.join("; ")
        );
        check.forced = hard;
    }
    let within = |v: f64, r: [f32; 2]| v >= f64::from(r[0]) - 1e-6 && v <= f64::from(r[1]) + 1e-6;
    let mut soft = |ok: bool, text: String| {
        if !ok {
            check.out_of_envelope.push(text);
        }
    };
    // A family is inside when its whole ranges are; `span` says a range
    // as `lo-hi` and a plain scenario's value as itself.
    let span = |lo: f64, hi: f64| match lo == hi {
        true => format!("{lo}"),
        false => format!("{lo}-{hi}"),
    };
    let [side_lo, side_hi] = scenario.side_range_m();
    soft(
        within(side_lo, e.side_m) && within(side_hi, e.side_m),
        format!(
            "side_m {} outside the trained {:?}",
            span(side_lo, side_hi),
            e.side_m
        ),
    );
    let [n_lo, n_hi] = scenario.buildings_range();
    let trained = usize::from(e.buildings[0])..=usize::from(e.buildings[1]);
    soft(
        trained.contains(&n_lo) && trained.contains(&n_hi),
        format!(
            "{} buildings outside the trained {:?}",
            span(n_lo as f64, n_hi as f64),
            e.buildings
        ),
    );
    soft(
        scenario.prisms.is_empty() && scenario.windows.is_none(),
        "buildings over polygons, which it sees as their enclosing cylinders (an envelope \
         does not record whether it trained on them)"
            .into(),
    );
    let [speed_lo, speed_hi] = scenario.target_speed_range();
    soft(
        within(speed_lo, e.target_speed) && within(speed_hi, e.target_speed),
        format!(
            "target speeds [{speed_lo}, {speed_hi}] outside the trained {:?}",
            e.target_speed
        ),
    );
    for warning in &check.out_of_envelope {
        eprintln!(
            "warning: {} flies outside its training envelope: {warning}",
            blob.name()
        );
    }
    Ok(check)
}

/// `random`, `greedy`, `lookahead`, `belief` (the causal ceiling: a planner
/// over the road-map belief), `oracle` (the clairvoyant ceiling, not a
/// controller), or a path to a `.tfdqn` blob (flown through the runtime's
/// integer path).
pub fn from_arg(arg: &str, scenario: &Scenario, seed: u64) -> anyhow::Result<Box<dyn Policy>> {
    from_arg_with(arg, scenario, seed, true)
}

/// [`from_arg`], with the runtime's lost-target sweep on or off; off is only
/// meaningful for a `.tfdqn` blob, and an error for anything else.
pub fn from_arg_with(
    arg: &str,
    scenario: &Scenario,
    seed: u64,
    sweep: bool,
) -> anyhow::Result<Box<dyn Policy>> {
    let flight = Flight::from(Search::from(sweep));
    Ok(PolicySource::from_arg(arg, scenario, seed, flight)?.make())
}

/// How a `--policy` flies, beyond its name: a blob's search for a lost
/// target, and the belief planner's budget per decision.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Flight {
    /// How a blob searches (the runtime's sweep); only a blob has one.
    pub search: Search,
    /// How hard `belief` thinks per decision.
    pub planner: PlannerConfig,
    /// What senses the target.
    pub sensor: Sensor,
}

/// The bytes of the detector blob file at `path` (a regular file of at
/// most the policy blob's size cap), not yet validated.
pub fn read_detector_file(path: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    base::input_file::read(path, runtime::host::policy_blob::MAX_BLOB_FILE_BYTES)
        .map_err(|e| anyhow::anyhow!("detector blob: {e}"))
}

/// What senses the target (`--sensor`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Sensor {
    /// The scenario's `[sensor]`: the target's true offset, with its noise
    /// and misses.
    #[default]
    Truth,
    /// The camera's frames through a detector blob
    /// (`perception::CameraSensor`), with look-alike traffic.
    Camera {
        /// The detector blob's bytes, validated.
        detector: &'static [u8],
        /// Look-alike cars (`None`: the scenario's `[camera] traffic`).
        traffic: Option<u32>,
    },
}

impl Sensor {
    /// The camera sensor of the detector blob at `path`, checked.
    pub fn camera(path: &std::path::Path, traffic: Option<u32>) -> anyhow::Result<Sensor> {
        let bytes = read_detector_file(path)?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        runtime::detector::Detector::load(bytes)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(Sensor::Camera {
            detector: bytes,
            traffic,
        })
    }

    /// The sensor's name in tables and JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Sensor::Truth => "truth",
            Sensor::Camera { .. } => "camera",
        }
    }

    /// A world sensor for one worker (`None`: the scenario's own).
    pub fn make(&self) -> Option<Box<dyn world::TargetSensor>> {
        match *self {
            Sensor::Truth => None,
            Sensor::Camera { detector, traffic } => {
                runtime::detector::Detector::load(detector).ok().map(|d| {
                    Box::new(perception::CameraSensor::new(d, traffic))
                        as Box<dyn world::TargetSensor>
                })
            }
        }
    }
}

impl From<Search> for Flight {
    /// A blob's search, the planner's default budget.
    fn from(search: Search) -> Flight {
        Flight {
            search,
            ..Flight::default()
        }
    }
}

/// A checked `--policy`, from which [`PolicySource::make`] makes as many
/// policies as there are worker threads, each the same as the others (every
/// policy forgets everything at reset), without checking or warning again.
pub enum PolicySource {
    /// `random`, seeded.
    Random(u64),
    /// `greedy`.
    Greedy,
    /// `lookahead` on the scenario's roads and reward.
    Lookahead(Box<Scenario>),
    /// `belief` on the scenario, thinking as the config says.
    Belief(Box<Scenario>, PlannerConfig),
    /// `oracle` on the scenario.
    Oracle(Box<Scenario>),
    /// A blob whose moves and envelope fit the scenario, flown with the
    /// sweep on or off.
    Blob {
        /// The validated blob.
        blob: Box<PolicyBlob>,
        /// How it searches for a lost target (the runtime's sweep).
        search: Search,
    },
}

impl PolicySource {
    /// Checks `arg` as [`from_arg_with`] does; a blob is read here, but its
    /// envelope is checked by [`blob_policy`] (see [`PolicySource::blob`]).
    pub fn from_arg(
        arg: &str,
        scenario: &Scenario,
        seed: u64,
        flight: Flight,
    ) -> anyhow::Result<PolicySource> {
        let search = flight.search;
        if search != Search::Grid && !is_blob(arg) {
            bail!("the sweep is part of the runtime's agent: turning it off or steering it by a belief needs a .tfdqn policy, not `{arg}`");
        }
        match arg {
            "random" => Ok(PolicySource::Random(seed)),
            "greedy" => Ok(PolicySource::Greedy),
            "lookahead" => Ok(PolicySource::Lookahead(Box::new(scenario.clone()))),
            "belief" => {
                // The planner's belief lives on the road map: one the
                // runtime refuses (over its capacity) would leave it blind.
                // A family draws its roads per episode; its base city is
                // checked here.
                let bytes = perception::road_map_of(&scenario.roads);
                let arena = runtime::Arena::square(scenario.side_m as f32);
                if let Err(e) = runtime::roadmap::RoadMap::load(&bytes, &arena) {
                    bail!(
                        "the belief planner cannot fly scenario {}: its road map is refused: {e}",
                        scenario.name
                    );
                }
                Ok(PolicySource::Belief(
                    Box::new(scenario.clone()),
                    flight.planner,
                ))
            }
            "oracle" if scenario.dynamics.multicopter().is_some() => bail!(
                "the oracle plans the discrete hop: under a multicopter its ceiling is the hop \
                 that bounds the multicopter (world::dynamics::Dynamics::hop_bound), which \
                 `tfdqn eval --policy oracle` flies (scenario {})",
                scenario.name
            ),
            "oracle" => Ok(PolicySource::Oracle(Box::new(scenario.clone()))),
            path if is_blob(path) => {
                let blob = read_blob(path)?;
                blob_policy(&blob, scenario, search, false)?;
                Ok(PolicySource::blob(blob, search))
            }
            other => bail!(
                "unknown policy `{other}`: give one of {} or a path to a .tfdqn file",
                BASELINES.join(", ")
            ),
        }
    }

    /// A blob already checked against its scenario by [`blob_policy`].
    pub fn blob(blob: PolicyBlob, search: Search) -> PolicySource {
        PolicySource::Blob {
            blob: Box::new(blob),
            search,
        }
    }

    /// One policy.
    pub fn make(&self) -> Box<dyn Policy> {
        match self {
            PolicySource::Random(seed) => Box::new(RandomPolicy::new(*seed)),
            PolicySource::Greedy => Box::new(Greedy::new()),
            PolicySource::Lookahead(scenario) => Box::new(Lookahead::for_scenario(scenario, 3)),
            PolicySource::Belief(scenario, cfg) => {
                Box::new(perception::BeliefPlanner::new(scenario, *cfg))
            }
            PolicySource::Oracle(scenario) => Box::new(Oracle::new(scenario.as_ref().clone())),
            PolicySource::Blob { blob, search } => {
                Box::new(perception::BlobPolicy::new(blob).with_search(*search))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shipped blob is found at the top of `policies/`, an experiment
    /// under `policies/experiments/`, and a scenario with neither has none.
    #[test]
    fn named_blobs_are_found_shipped_first_then_among_the_experiments() {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("eval/ sits in the repository");
        let check = |name: &str, expected: Option<&str>| {
            assert_eq!(
                find_named_blob_under(repo, name).as_deref(),
                expected,
                "{name}"
            );
        };
        check("paper-n3", Some("policies/paper-n3.tfdqn"));
        check(
            "paper-n5-multicopter",
            Some("policies/experiments/paper-n5-multicopter.tfdqn"),
        );
        check("random-n5", None);
    }
}
