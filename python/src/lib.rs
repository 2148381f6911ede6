//! The tfdqn world as a Gymnasium environment: the Rust side of the `tfdqn`
//! Python package (`pip install ./python`), imported as `tfdqn._core`.
//!
//! # Layers
//!
//! 1. [`episode`]: one [`world::World`] with the runtime's tracker and
//!    observation encoder; a step reports Algorithm 1's reward and flags.
//! 2. [`vector`]: N episodes stepped together with Gymnasium's next-step
//!    autoreset, writing into the caller's numpy buffers with the GIL
//!    released.
//! 3. [`render`]: a top-down RGB frame.
//! 4. The Python classes: [`env::Env`], [`vector::VecEnv`] and
//!    [`baseline::Baseline`]; `tfdqn/__init__.py` and its modules make them
//!    Gymnasium environments and register one per shipped scenario.
//! 5. Blobs both ways: [`policy::Policy`] flies a `.tfdqn` blob through the
//!    runtime, [`policy::evaluate`] is `tfdqn eval --json`, and
//!    [`export::export_layers`] writes a network trained in Python as a blob
//!    through `tfdqn export`'s quantiser and gate.
//!
//! # Errors
//!
//! Bad input (an unknown scenario or an invalid file, an action out of
//! range, a buffer of the wrong length or type) raises `ValueError` with the
//! Rust error's text; nothing here panics on what Python passes in.
//!
//! # Seeds
//!
//! `reset(seed)` resets the world with episode seed `seed` itself: the
//! episode `tfdqn eval --seed S` flies as its episode `k` has seed
//! [`eval_episode_seed`]`(S, k)`.
#![deny(unsafe_code)]

pub mod baseline;
pub mod env;
pub mod episode;
pub mod export;
pub mod policy;
pub mod render;
pub mod vector;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use world::scenario::BUILTIN;
use world::Scenario;

/// Loads a shipped scenario or a TOML file, its error as `ValueError`.
pub(crate) fn load_scenario(name_or_path: &str) -> PyResult<Scenario> {
    Scenario::load(name_or_path).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The observation contract named `name` (`"v1"`, `"v2"`), as `ValueError`
/// for another.
pub(crate) fn contract_of(name: &str) -> PyResult<runtime::Contract> {
    runtime::Contract::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "contract {name:?} is not an observation contract: give \"v1\" (the paper's 41 \
             features) or \"v2\" (60: v1, the vehicle's own motion, the road-map belief, \
             the obstacles' nearest wall points)"
        ))
    })
}

/// An observation contract's length, hashed id, spec text and feature
/// names: what `tfdqn.contract(name)` gives.
#[pyfunction]
fn contract_info(name: &str) -> PyResult<(usize, u32, &'static str, Vec<&'static str>)> {
    let c = contract_of(name)?;
    Ok((c.len(), c.id(), c.spec(), c.feature_names().to_vec()))
}

/// The shipped scenarios' names, in `tfdqn scenarios` order.
#[pyfunction]
fn scenarios() -> Vec<&'static str> {
    BUILTIN.iter().map(|(name, _)| *name).collect()
}

/// The seed of evaluation episode `k` of `tfdqn eval --seed seed`.
#[pyfunction]
fn eval_episode_seed(seed: u64, k: u64) -> u64 {
    world::eval::eval_episode_seed(seed, k)
}

/// The seed of training episode `k` of a run with seed `seed`.
#[pyfunction]
fn training_episode_seed(seed: u64, k: u64) -> u64 {
    world::eval::training_episode_seed(seed, k)
}

/// `base::rng::derive_seed`: the sub-stream seeds the vector env's
/// autoresets use.
#[pyfunction]
fn derive_seed(seed: u64, stream: u64) -> u64 {
    world::rng::derive_seed(seed, stream)
}

/// The Python module `tfdqn._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("OBS_LEN", episode::OBS_LEN)?;
    m.add("MAX_NUM_ENVS", vector::MAX_NUM_ENVS)?;
    m.add("OBS_SPEC_ID", runtime::Contract::V1.id())?;
    m.add("OBS_SPEC", runtime::Contract::V1.spec())?;
    m.add("FEATURE_LIMIT", runtime::observation::FEATURE_LIMIT)?;
    m.add(
        "FEATURE_NAMES",
        runtime::Contract::V1.feature_names().to_vec(),
    )?;
    m.add_function(wrap_pyfunction!(scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(contract_info, m)?)?;
    m.add_function(wrap_pyfunction!(eval_episode_seed, m)?)?;
    m.add_function(wrap_pyfunction!(training_episode_seed, m)?)?;
    m.add_function(wrap_pyfunction!(derive_seed, m)?)?;
    m.add_class::<env::Env>()?;
    m.add_class::<vector::VecEnv>()?;
    m.add_class::<baseline::Baseline>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(policy::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(export::export_layers, m)?)?;
    m.add("MAX_RECIPE_CHARS", export::MAX_RECIPE_CHARS)?;
    Ok(())
}
