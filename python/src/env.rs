//! One world for Python (`tfdqn._core.Env`); the Python class
//! `tfdqn.env.TfdqnEnv` wraps it as a `gymnasium.Env`.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray1, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::episode::{Episode, StepReport};
use crate::render::{frame, MAX_SIDE_PX};

/// One world, its observation and its frames.
#[pyclass(module = "tfdqn._core")]
pub struct Env {
    pub(crate) episode: Episode,
}

/// The `info` dict of a step (or, with every flag false, of a reset), with
/// the shield's allowed moves of the tick now (`action_mask`).
fn info<'py>(py: Python<'py>, e: &Episode, r: &StepReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mask: Vec<bool> = (0..e.n_actions()).map(|i| e.allowed(i)).collect();
    d.set_item("action_mask", PyArray1::from_vec(py, mask))?;
    d.set_item("visible", r.visible)?;
    d.set_item("occluded", r.occluded)?;
    d.set_item("collided", r.collided)?;
    d.set_item("detected", r.detected)?;
    d.set_item("distance_m", r.distance_m)?;
    d.set_item("tick", r.tick)?;
    Ok(d)
}

/// The frame of `e` as a numpy `side x side x 3` uint8 array.
pub(crate) fn frame_array<'py>(
    py: Python<'py>,
    e: &Episode,
    side: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    if !(1..=MAX_SIDE_PX).contains(&side) {
        return Err(PyValueError::new_err(format!(
            "frame side {side} px is out of range 1..={MAX_SIDE_PX}"
        )));
    }
    let rgb = frame(e.world(), side);
    let a = Array3::from_shape_vec((side, side, 3), rgb)
        .map_err(|err| PyValueError::new_err(err.to_string()))?;
    Ok(a.into_pyarray(py))
}

#[pymethods]
impl Env {
    /// A world on `scenario` (a shipped name or a path to a TOML file),
    /// observed through `contract` (`"v1"`, `"v2"`).
    #[new]
    #[pyo3(signature = (scenario, contract="v1"))]
    fn new(scenario: &str, contract: &str) -> PyResult<Env> {
        let contract = crate::contract_of(contract)?;
        Ok(Env {
            episode: Episode::with_contract(crate::load_scenario(scenario)?, contract),
        })
    }

    /// Features of its observation: its contract's.
    #[getter]
    fn obs_len(&self) -> usize {
        self.episode.obs().len()
    }

    /// Its observation contract's name.
    #[getter]
    fn contract(&self) -> &'static str {
        self.episode.contract().name()
    }

    /// Number of moves (the size of the `Discrete` action space).
    #[getter]
    fn n_actions(&self) -> usize {
        self.episode.n_actions()
    }

    /// The scenario's name.
    #[getter]
    fn scenario_name(&self) -> String {
        self.episode.world().scenario().name.clone()
    }

    /// The scenario's `t_max`, ticks.
    #[getter]
    fn t_max(&self) -> u32 {
        self.episode.world().scenario().t_max
    }

    /// The moves' names, in index order.
    #[getter]
    fn action_names(&self) -> Vec<&'static str> {
        self.episode
            .world()
            .scenario()
            .uav
            .actions()
            .iter()
            .map(|a| a.name())
            .collect()
    }

    /// Starts the episode with episode seed `seed`; returns `(obs, info)`.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        self.episode.reset(seed);
        let obs = PyArray1::from_slice(py, self.episode.obs());
        Ok((obs, info(py, &self.episode, &self.episode.report())?))
    }

    /// Takes move `action`; returns `(obs, reward, terminated, truncated, info)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let r = self
            .episode
            .step(action)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let obs = PyArray1::from_slice(py, self.episode.obs());
        Ok((
            obs,
            r.reward,
            r.terminated,
            r.truncated,
            info(py, &self.episode, &r)?,
        ))
    }

    /// The top-down frame now (`side` x `side` x 3 uint8).
    #[pyo3(signature = (side=crate::render::DEFAULT_SIDE_PX))]
    fn render<'py>(&self, py: Python<'py>, side: usize) -> PyResult<Bound<'py, PyArray3<u8>>> {
        frame_array(py, &self.episode, side)
    }
}
