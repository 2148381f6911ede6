//! A `.tfdqn` blob for Python (`tfdqn._core.Policy`), and `tfdqn eval` as a
//! function (`tfdqn._core.evaluate`).
//!
//! A policy acts two ways:
//! - [`Policy::act`]: the blob's integer network on one observation (of
//!   its contract: a v2 blob's from an environment made with
//!   `contract="v2"`), its best move among an action mask (the
//!   environment's `info["action_mask"]`, the shield's allowed moves). A
//!   pure function of its arguments, for learners and batch scoring.
//! - [`Policy::decide`]: the runtime's whole decide path on an environment's
//!   current tick, exactly as `tfdqn eval`, SITL and the firmware fly the
//!   blob: tracker, shield, the lost-target sweep, and for a contract v2
//!   blob its own motion and the road-map belief. It keeps that memory
//!   between calls, so it follows one episode at a time, and the move it
//!   returns is the move that episode must fly next.
//!
//! [`evaluate`] is `tfdqn eval --json`: the same function in the `eval`
//! crate, so its figures are the CLI's by construction.

use numpy::{PyArray1, PyReadonlyArray1};
use perception::{BlobPolicy, Search};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use runtime::{ActionMask, Observation, PolicyBlob};
use world::policy::Policy as _;

use crate::env::Env;

/// An error from Rust as a Python `ValueError`, with its whole chain of causes.
pub(crate) fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

/// The search switch as Python names it: `"grid"`, `"belief"` or `"off"`.
fn search_of(name: &str) -> PyResult<Search> {
    match name {
        "grid" => Ok(Search::Grid),
        "belief" => Ok(Search::Belief),
        "off" => Ok(Search::Off),
        other => Err(PyValueError::new_err(format!(
            "search {other:?} is not a search: give \"grid\" (the runtime's sweep, the default), \
             \"belief\" (the sweep to the road-map belief) or \"off\" (no sweep)"
        ))),
    }
}

/// The name Python gives a search.
fn search_name(search: Search) -> &'static str {
    match search {
        Search::Grid => "grid",
        Search::Belief => "belief",
        Search::Off => "off",
    }
}

/// Where [`Policy::decide`] last decided: which episode, which tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Decided {
    episode: u64,
    tick: u32,
}

/// A validated blob, flown through the runtime.
#[pyclass(module = "tfdqn._core")]
pub struct Policy {
    path: String,
    blob: PolicyBlob,
    shield: bool,
    search: Search,
    /// The decide path flying the blob (`tfdqn eval`'s policy).
    agent: BlobPolicy,
    last: Option<Decided>,
}

impl Policy {
    /// The observation `obs` padded to the runtime's width, checked.
    fn observation(&self, obs: &PyReadonlyArray1<'_, f32>) -> PyResult<Observation> {
        let obs = obs
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("obs: {e}")))?;
        let len = self.blob.blob().contract().len();
        // An environment observes through one contract; a blob reads its own.
        if obs.len() != len {
            return Err(PyValueError::new_err(format!(
                "obs has {} features, but {} reads {len} (observation contract {}){}",
                obs.len(),
                self.blob.name(),
                self.blob.blob().contract().name(),
                if len > obs.len() {
                    ": observe through its contract (tfdqn.make(scenario, contract=\"v2\")), \
                     or fly it with decide(env)"
                } else {
                    ": observe through its contract (contract=\"v1\")"
                }
            )));
        }
        if let Some(bad) = obs.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "obs[{bad}] is {}: an observation is finite",
                obs[bad]
            )));
        }
        let mut o = Observation([0.0; runtime::OBS_LEN]);
        o.0[..len].copy_from_slice(obs);
        Ok(o)
    }

    /// `mask` (one bool per move) as the runtime's mask, checked.
    fn mask(&self, mask: Option<PyReadonlyArray1<'_, bool>>) -> PyResult<ActionMask> {
        let n = self.blob.blob().action_set().len();
        let Some(mask) = mask else {
            return Ok(ActionMask::first(n));
        };
        let mask = mask
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("action_mask: {e}")))?;
        if mask.len() != n {
            return Err(PyValueError::new_err(format!(
                "action_mask has {} entries, but {} scores {n} moves",
                mask.len(),
                self.blob.name()
            )));
        }
        let bits = mask
            .iter()
            .enumerate()
            .filter(|(_, &on)| on)
            .fold(0u8, |bits, (i, _)| bits | 1 << i);
        let allowed = ActionMask::from_bits(bits);
        if allowed.is_empty() {
            return Err(PyValueError::new_err(
                "action_mask allows no move: the environment's mask always allows one",
            ));
        }
        Ok(allowed)
    }
}

#[pymethods]
impl Policy {
    /// Loads and validates the blob at `path`. `shield` and `search` set
    /// how `decide` flies it (the firmware's defaults: the shield on, the
    /// grid sweep; a contract v2 blob sweeps to its belief).
    #[new]
    #[pyo3(signature = (path, *, shield=true, search="grid"))]
    fn new(path: &str, shield: bool, search: &str) -> PyResult<Policy> {
        let search = search_of(search)?;
        let blob = eval::policies::read_blob(path).map_err(value_error)?;
        let agent = BlobPolicy::new(&blob)
            .with_search(search)
            .with_shield(shield);
        Ok(Policy {
            path: path.to_owned(),
            blob,
            shield,
            search,
            agent,
            last: None,
        })
    }

    /// The path it was loaded from.
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// Its name in tables: the file name.
    #[getter]
    fn name(&self) -> &str {
        self.blob.name()
    }

    /// Its observation contract: `"v1"` or `"v2"`.
    #[getter]
    fn contract(&self) -> &'static str {
        self.blob.blob().contract().name()
    }

    /// Features its network reads (41 for v1, 60 for v2).
    #[getter]
    fn obs_len(&self) -> usize {
        self.blob.blob().contract().len()
    }

    /// Moves its network scores.
    #[getter]
    fn n_actions(&self) -> usize {
        self.blob.blob().action_set().len()
    }

    /// Whether `decide` flies with the shield.
    #[getter]
    fn shield(&self) -> bool {
        self.shield
    }

    /// How `decide` searches for a target lost for long: `"grid"`,
    /// `"belief"` or `"off"` (a v2 blob's `"grid"` flies `"belief"`).
    #[getter]
    fn search(&self) -> &'static str {
        search_name(self.search)
    }

    /// The blob's metadata (scenario, training steps, writer, export gate,
    /// envelope) as JSON text; `tfdqn.Policy.metadata` parses it.
    #[getter]
    fn metadata_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.blob.blob().metadata())
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// The integer network's Q-values of `obs`, dequantised (float32, one
    /// per move).
    fn q_values<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let q = self.blob.blob().q_values(&self.observation(&obs)?);
        let values: Vec<f32> = (0..q.raw().len())
            .filter_map(|i| q.dequantized(i))
            .collect();
        Ok(PyArray1::from_vec(py, values))
    }

    /// The network's best move for `obs` among `action_mask` (every move
    /// when `None`), ties to the lowest index: the runtime's choice, on the
    /// integer Q-values.
    #[pyo3(signature = (obs, action_mask=None))]
    fn act(
        &self,
        obs: PyReadonlyArray1<'_, f32>,
        action_mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> PyResult<usize> {
        let o = self.observation(&obs)?;
        let mask = self.mask(action_mask)?;
        self.blob
            .blob()
            .q_values(&o)
            .best_in(mask)
            .ok_or_else(|| PyValueError::new_err("the network scores none of the allowed moves"))
    }

    /// The move the runtime's decide path flies at `env`'s current tick.
    ///
    /// A new episode (a reset) starts the policy's memory afresh; within
    /// one, each tick is decided once, and the move returned must be the
    /// one `env` steps with.
    fn decide(&mut self, env: &Env) -> PyResult<usize> {
        let world = env.episode.world();
        let now = Decided {
            episode: env.episode.id(),
            tick: world.tick(),
        };
        match self.last {
            Some(last) if last.episode == now.episode && last.tick >= now.tick => {
                return Err(PyValueError::new_err(format!(
                    "decide() already decided tick {} of this episode: step the environment \
                     with that move first",
                    last.tick
                )));
            }
            Some(last) if last.episode == now.episode => {}
            _ => self.agent.reset(0),
        }
        if world.done() {
            return Err(PyValueError::new_err(
                "the episode is over (terminated or truncated): reset the environment first",
            ));
        }
        let action = self.agent.act(&world.sense());
        self.last = Some(now);
        world
            .scenario()
            .uav
            .actions()
            .iter()
            .position(|&a| a == action)
            .ok_or_else(|| {
                PyValueError::new_err(format!(
                    "{} flew {}, which {} does not offer: its vehicle differs from the scenario's",
                    self.blob.name(),
                    action.name(),
                    world.scenario().name
                ))
            })
    }

    /// This episode's shield counters so far, as `decide` flew it:
    /// `interventions`, then by cause `static_blocks`, `moving_blocks`,
    /// `altitude_masks`, `arena_masks`, and `forced` (ticks with no safe
    /// move, the least bad one flown).
    fn shield_counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.agent.counters();
        let d = PyDict::new(py);
        d.set_item("interventions", c.interventions)?;
        d.set_item("static_blocks", c.static_blocks)?;
        d.set_item("moving_blocks", c.moving_blocks)?;
        d.set_item("altitude_masks", c.altitude_masks)?;
        d.set_item("arena_masks", c.arena_masks)?;
        d.set_item("forced", c.forced)?;
        Ok(d)
    }
}

/// `tfdqn eval --json`'s object as JSON text: `policy_arg` (a baseline's
/// name or a `.tfdqn` path) flown on `episodes` episodes of `scenario` from
/// `seed`, with `search`, under `dynamics` (the scenario's own when
/// `None`), a blob outside its envelope if `force`, on `jobs` threads.
#[pyfunction]
#[pyo3(signature = (policy_arg, scenario, episodes, seed, search, dynamics, force, jobs))]
#[allow(clippy::too_many_arguments, reason = "one per `eval` flag")]
pub fn evaluate(
    py: Python<'_>,
    policy_arg: &str,
    scenario: &str,
    episodes: u64,
    seed: u64,
    search: &str,
    dynamics: Option<&str>,
    force: bool,
    jobs: Option<usize>,
) -> PyResult<String> {
    let search = search_of(search)?;
    if !(1..=trainer::config::MAX_EPISODES).contains(&episodes) {
        return Err(PyValueError::new_err(format!(
            "episodes must be 1 to {}, got {episodes}",
            trainer::config::MAX_EPISODES
        )));
    }
    let jobs = match jobs {
        Some(0) => return Err(PyValueError::new_err("jobs must be at least 1")),
        Some(n) => n,
        None => eval::default_jobs(),
    };
    let run = || -> anyhow::Result<serde_json::Value> {
        let scenario = world::Scenario::load(scenario)?;
        let tick_ms = eval::own_tick_ms(&scenario);
        let scenario = eval::with_dynamics(scenario, dynamics, tick_ms)?;
        let flight = eval::policies::Flight {
            search,
            ..Default::default()
        };
        let e = eval::evaluate_with(
            scenario,
            policy_arg,
            episodes,
            seed,
            flight,
            force,
            jobs,
            &|_| {},
        )?;
        Ok(e.to_json())
    };
    let json = py.detach(run).map_err(value_error)?;
    Ok(json.to_string())
}
