//! The world's baselines driven from Python (`tfdqn._core.Baseline`): the
//! same `random` and `greedy` policies `tfdqn eval --policy` flies, acting on
//! what a [`crate::env::Env`]'s world senses. The tests fly them through the
//! Python environment and compare the episodes with the CLI's.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use world::policy::{Greedy, Policy, RandomPolicy};

use crate::env::Env;

/// A baseline policy.
#[pyclass(module = "tfdqn._core")]
pub struct Baseline {
    policy: Box<dyn Policy + Send + Sync>,
}

#[pymethods]
impl Baseline {
    /// `random` (seeded with `seed`, as `tfdqn eval --seed`) or `greedy`.
    #[new]
    #[pyo3(signature = (name, seed=0))]
    fn new(name: &str, seed: u64) -> PyResult<Baseline> {
        let policy: Box<dyn Policy + Send + Sync> = match name {
            "random" => Box::new(RandomPolicy::new(seed)),
            "greedy" => Box::new(Greedy::new()),
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown baseline `{other}`: give random or greedy"
                )))
            }
        };
        Ok(Baseline { policy })
    }

    /// Forgets the last episode; `episode_seed` seeds its randomness
    /// (`world::eval::run_episode` resets the policy with the episode seed).
    fn reset(&mut self, episode_seed: u64) {
        self.policy.reset(episode_seed);
    }

    /// The move index for `env`'s world now.
    fn act(&mut self, env: PyRef<'_, Env>) -> usize {
        self.policy.act(&env.episode.world().sense()).index()
    }
}
