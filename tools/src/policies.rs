//! Turning a `--policy` argument into a policy.

use anyhow::{bail, Context};
use runtime::PolicyBlob;
use world::policy::{Greedy, Lookahead, Oracle, Policy, RandomPolicy};
use world::Scenario;

/// The names `--policy` accepts besides a `.tfdqn` path.
pub const BASELINES: [&str; 4] = ["random", "greedy", "lookahead", "oracle"];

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

/// `blob` flown by the runtime's agent on `scenario`, with the sweep on or off.
pub fn blob_policy(
    blob: &PolicyBlob,
    scenario: &Scenario,
    sweep: bool,
) -> anyhow::Result<Box<dyn Policy>> {
    let policy = trainer::blob_policy::BlobPolicy::new(blob);
    let (blob_moves, scenario_moves) = (blob.blob().action_set().len(), scenario.uav.n_actions());
    if blob_moves != scenario_moves {
        bail!(
            "policy {} was made for {blob_moves} moves ({}), but scenario {} offers {scenario_moves}",
            blob.name(),
            blob.blob().action_set().name(),
            scenario.name
        );
    }
    Ok(Box::new(policy.with_sweep(sweep)))
}

/// `random`, `greedy`, `lookahead`, `oracle` (the clairvoyant ceiling, not a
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
    if !sweep && !is_blob(arg) {
        bail!("the sweep is part of the runtime's agent: turning it off needs a .tfdqn policy, not `{arg}`");
    }
    match arg {
        "random" => Ok(Box::new(RandomPolicy::new(seed))),
        "greedy" => Ok(Box::new(Greedy::new())),
        "lookahead" => Ok(Box::new(Lookahead::new(
            scenario.roads.clone(),
            scenario.reward.clone(),
            0.5 * (scenario.target.speed_min + scenario.target.speed_max),
            3,
        ))),
        "oracle" => Ok(Box::new(Oracle::new(scenario.clone()))),
        path if is_blob(path) => blob_policy(&read_blob(path)?, scenario, sweep),
        other => bail!(
            "unknown policy `{other}`: give one of {} or a path to a .tfdqn file",
            BASELINES.join(", ")
        ),
    }
}
