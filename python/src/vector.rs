//! N worlds stepped together in Rust, with Gymnasium 1.x's next-step autoreset.
//!
//! [`Batch::step`] takes one action per world and writes observations,
//! rewards and flags into the caller's buffers (the Python side's
//! preallocated numpy arrays); [`VecEnv`] runs it with the GIL released.
//!
//! The step writes, per world, the shield's allowed moves too
//! (`Episode::allowed`, the `action_mask` rows).
//!
//! Autoreset ("next-step", Gymnasium's default for vector environments): the
//! step on which world `i` terminates or truncates reports it as usual; on
//! world `i`'s next step its action is ignored, the world starts a new
//! episode, and that step reports the new episode's first observation with
//! reward 0 and both flags false. World `i` reset with seed `s` flies episode
//! seed `s`, then `derive_seed(s, 1)`, `derive_seed(s, 2)`, ... on its
//! autoresets (`base::rng::derive_seed`), so a vector run is reproducible
//! from its reset seeds alone. Stable-Baselines3's adapter asks for
//! same-step autoreset instead (a `final_obs` buffer, [`Batch::step`]): the
//! ending step already reports the next episode's first observation, with
//! the same seeds.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use world::rng::derive_seed;

use crate::episode::{Episode, StepError, StepReport};

/// The caller's buffers for one vector step, one row per world.
pub struct Buffers<'a> {
    /// `n x obs_len` observations, row-major.
    pub obs: &'a mut [f32],
    /// Rewards.
    pub reward: &'a mut [f64],
    /// Ended on a collision.
    pub terminated: &'a mut [bool],
    /// Reached `t_max`.
    pub truncated: &'a mut [bool],
    /// Algorithm 1's visible branch.
    pub visible: &'a mut [bool],
    /// Line of sight blocked.
    pub occluded: &'a mut [bool],
    /// Inside a building.
    pub collided: &'a mut [bool],
    /// Horizontal UAV-target distance, metres.
    pub distance_m: &'a mut [f64],
    /// The camera reported the target (visible, and not a sensor miss).
    pub detected: &'a mut [bool],
    /// Ticks since the world's episode began.
    pub tick: &'a mut [u32],
    /// `n x n_actions` row-major: the moves the shield allows each world
    /// now (`Episode::allowed`).
    pub action_mask: &'a mut [bool],
}

impl Buffers<'_> {
    fn write(&mut self, i: usize, e: &Episode, r: &StepReport) {
        let k = e.obs().len();
        self.obs[i * k..(i + 1) * k].copy_from_slice(e.obs());
        self.reward[i] = r.reward;
        self.terminated[i] = r.terminated;
        self.truncated[i] = r.truncated;
        self.visible[i] = r.visible;
        self.occluded[i] = r.occluded;
        self.collided[i] = r.collided;
        self.distance_m[i] = r.distance_m;
        self.detected[i] = r.detected;
        self.tick[i] = r.tick;
        let n = e.n_actions();
        for (a, m) in self.action_mask[i * n..(i + 1) * n].iter_mut().enumerate() {
            *m = e.allowed(a);
        }
    }
}

/// Where a same-step autoreset puts each ending world's last observation
/// and action mask (rows as in [`Buffers`]).
pub struct Finals<'a> {
    /// `n x obs_len`.
    pub obs: &'a mut [f32],
    /// `n x n_actions`.
    pub action_mask: &'a mut [bool],
}

/// The worlds and their autoreset state.
pub struct Batch {
    /// A world as built, never stepped: what every world shares (the
    /// scenario, its moves), readable even with no worlds.
    template: Episode,
    episodes: Vec<Episode>,
    /// The seed each world was last reset with by the caller.
    seeds: Vec<u64>,
    /// Autoresets since then.
    restarts: Vec<u64>,
    /// Whether the world's last step ended its episode.
    ended: Vec<bool>,
}

impl Batch {
    /// `n` worlds on one scenario.
    pub fn new(first: Episode, n: usize) -> Batch {
        Batch {
            episodes: vec![first.clone(); n],
            template: first,
            seeds: vec![0; n],
            restarts: vec![0; n],
            ended: vec![false; n],
        }
    }

    /// Number of worlds.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether there are no worlds ([`VecEnv`] refuses zero).
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// The scenario every world flies, as a world that never steps.
    fn template(&self) -> &Episode {
        &self.template
    }

    /// Resets every world, world `i` with `seeds[i]`.
    pub fn reset(&mut self, seeds: &[u64], out: &mut Buffers<'_>) {
        for (i, e) in self.episodes.iter_mut().enumerate() {
            e.reset(seeds[i]);
            self.seeds[i] = seeds[i];
            self.restarts[i] = 0;
            self.ended[i] = false;
            out.write(i, e, &e.report());
        }
    }

    /// One step of every world, autoresetting those whose last step ended.
    /// Every action is checked before any world moves.
    pub fn step(
        &mut self,
        actions: &[i64],
        out: &mut Buffers<'_>,
        mut final_obs: Option<Finals<'_>>,
    ) -> Result<(), (usize, StepError)> {
        for (i, (&a, e)) in actions.iter().zip(&self.episodes).enumerate() {
            if !self.ended[i] {
                e.action(a).map_err(|err| (i, err))?;
            }
        }
        for (i, (&a, e)) in actions.iter().zip(self.episodes.iter_mut()).enumerate() {
            let report = if self.ended[i] {
                self.restarts[i] += 1;
                e.reset(derive_seed(self.seeds[i], self.restarts[i]));
                self.ended[i] = false;
                e.report()
            } else {
                // Checked above, and a world that has not ended can step.
                let r = e.step(a).map_err(|err| (i, err))?;
                let ended = r.terminated || r.truncated;
                match final_obs.as_mut() {
                    Some(last) if ended => {
                        // Same-step autoreset: the last observation and its
                        // mask aside, the next episode's first in their place.
                        let k = e.obs().len();
                        last.obs[i * k..(i + 1) * k].copy_from_slice(e.obs());
                        let k = e.n_actions();
                        for (a, m) in last.action_mask[i * k..(i + 1) * k].iter_mut().enumerate() {
                            *m = e.allowed(a);
                        }
                        self.restarts[i] += 1;
                        e.reset(derive_seed(self.seeds[i], self.restarts[i]));
                    }
                    _ => self.ended[i] = ended,
                }
                r
            };
            out.write(i, e, &report);
        }
        Ok(())
    }
}

/// N worlds stepped in Rust (`tfdqn._core.VecEnv`); the Python class
/// `tfdqn.vector.TfdqnVectorEnv` owns the buffers and speaks Gymnasium.
#[pyclass(module = "tfdqn._core")]
pub struct VecEnv {
    batch: Batch,
}

/// A readable, writable, C-contiguous view of a numpy array, or the error.
macro_rules! slice_mut {
    ($arr:expr, $name:literal, $len:expr) => {{
        let len = $len;
        if $arr.len() != len {
            return Err(PyValueError::new_err(format!(
                "{} has {} elements, expected {}",
                $name,
                $arr.len(),
                len
            )));
        }
        $arr.try_readwrite()
            .map_err(|e| PyValueError::new_err(format!("{}: {e}", $name)))?
    }};
}

fn as_mut<'a, T: numpy::Element>(
    rw: &'a mut numpy::PyReadwriteArray<'_, T, impl numpy::ndarray::Dimension>,
    name: &str,
) -> PyResult<&'a mut [T]> {
    rw.as_slice_mut()
        .map_err(|e| PyValueError::new_err(format!("{name}: {e} (a C-contiguous array is needed)")))
}

/// The caller's numpy arrays for one vector call, in `Buffers`' order.
struct Arrays<'a, 'py> {
    obs: &'a Bound<'py, PyArray2<f32>>,
    reward: &'a Bound<'py, PyArray1<f64>>,
    terminated: &'a Bound<'py, PyArray1<bool>>,
    truncated: &'a Bound<'py, PyArray1<bool>>,
    visible: &'a Bound<'py, PyArray1<bool>>,
    occluded: &'a Bound<'py, PyArray1<bool>>,
    collided: &'a Bound<'py, PyArray1<bool>>,
    distance_m: &'a Bound<'py, PyArray1<f64>>,
    detected: &'a Bound<'py, PyArray1<bool>>,
    tick: &'a Bound<'py, PyArray1<u32>>,
    action_mask: &'a Bound<'py, PyArray2<bool>>,
}

impl<'a, 'py> Arrays<'a, 'py> {
    /// The ten buffers, in `Buffers`' order, each checked to be the numpy
    /// array it must be; a wrong one is a `TypeError` naming it, the dtype
    /// and shape it wants, and what it got.
    fn of(b: [&'a Bound<'py, PyAny>; 11]) -> PyResult<Arrays<'a, 'py>> {
        let [obs, reward, terminated, truncated, visible, occluded, collided, distance_m, detected, tick, action_mask] =
            b;
        Ok(Arrays {
            obs: buffer(obs, "obs", "float32", "(num_envs, obs_len)")?,
            reward: buffer(reward, "reward", "float64", "(num_envs,)")?,
            terminated: buffer(terminated, "terminated", "bool", "(num_envs,)")?,
            truncated: buffer(truncated, "truncated", "bool", "(num_envs,)")?,
            visible: buffer(visible, "visible", "bool", "(num_envs,)")?,
            occluded: buffer(occluded, "occluded", "bool", "(num_envs,)")?,
            collided: buffer(collided, "collided", "bool", "(num_envs,)")?,
            distance_m: buffer(distance_m, "distance_m", "float64", "(num_envs,)")?,
            detected: buffer(detected, "detected", "bool", "(num_envs,)")?,
            tick: buffer(tick, "tick", "uint32", "(num_envs,)")?,
            action_mask: buffer(action_mask, "action_mask", "bool", "(num_envs, n_actions)")?,
        })
    }
}

/// `any` as the numpy array of `T` with dimensions `D` a buffer must be.
fn buffer<'a, 'py, T: numpy::Element, D: numpy::ndarray::Dimension>(
    any: &'a Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
    shape: &str,
) -> PyResult<&'a Bound<'py, numpy::PyArray<T, D>>> {
    any.cast::<numpy::PyArray<T, D>>().map_err(|_| {
        let got = match (any.getattr("dtype"), any.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("an array of {d} with shape {s}"),
            _ => match any.get_type().name() {
                Ok(n) => format!("a {n}"),
                Err(_) => "something else".to_owned(),
            },
        };
        PyTypeError::new_err(format!(
            "{name} must be a numpy array of {dtype} with shape {shape}, got {got}"
        ))
    })
}

impl Arrays<'_, '_> {
    /// Runs `f` on the arrays of `n` worlds as [`Buffers`], each checked
    /// for its length, writability and layout first.
    fn with<R>(
        &self,
        n: usize,
        (obs_len, n_actions): (usize, usize),
        f: impl FnOnce(&mut Buffers<'_>) -> R,
    ) -> PyResult<R> {
        let Arrays {
            obs,
            reward,
            terminated,
            truncated,
            visible,
            occluded,
            collided,
            distance_m,
            detected,
            tick,
            action_mask,
        } = self;
        let mut o = slice_mut!(obs, "obs", n * obs_len);
        let mut r = slice_mut!(reward, "reward", n);
        let mut te = slice_mut!(terminated, "terminated", n);
        let mut tr = slice_mut!(truncated, "truncated", n);
        let mut vi = slice_mut!(visible, "visible", n);
        let mut oc = slice_mut!(occluded, "occluded", n);
        let mut co = slice_mut!(collided, "collided", n);
        let mut di = slice_mut!(distance_m, "distance_m", n);
        let mut de = slice_mut!(detected, "detected", n);
        let mut ti = slice_mut!(tick, "tick", n);
        let mut am = slice_mut!(action_mask, "action_mask", n * n_actions);
        let mut out = Buffers {
            obs: as_mut(&mut o, "obs")?,
            reward: as_mut(&mut r, "reward")?,
            terminated: as_mut(&mut te, "terminated")?,
            truncated: as_mut(&mut tr, "truncated")?,
            visible: as_mut(&mut vi, "visible")?,
            occluded: as_mut(&mut oc, "occluded")?,
            collided: as_mut(&mut co, "collided")?,
            distance_m: as_mut(&mut di, "distance_m")?,
            detected: as_mut(&mut de, "detected")?,
            tick: as_mut(&mut ti, "tick")?,
            action_mask: as_mut(&mut am, "action_mask")?,
        };
        Ok(f(&mut out))
    }
}

/// Most worlds one vector env steps: its buffers and worlds are allocated
/// up front, and a count past this (a typo, `10**9`) would ask for
/// terabytes and abort the interpreter instead of raising.
pub const MAX_NUM_ENVS: usize = 4096;

#[pymethods]
impl VecEnv {
    /// `num_envs` worlds on the scenario `scenario` (a shipped name or a TOML path).
    #[new]
    #[pyo3(signature = (scenario, num_envs, contract="v1"))]
    fn new(scenario: &str, num_envs: usize, contract: &str) -> PyResult<VecEnv> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        if num_envs > MAX_NUM_ENVS {
            return Err(PyValueError::new_err(format!(
                "num_envs {num_envs} is more than {MAX_NUM_ENVS} worlds (MAX_NUM_ENVS): \
                 run several vector envs for more"
            )));
        }
        let contract = crate::contract_of(contract)?;
        let first = Episode::with_contract(crate::load_scenario(scenario)?, contract);
        Ok(VecEnv {
            batch: Batch::new(first, num_envs),
        })
    }

    /// Features of each world's observation: its contract's.
    #[getter]
    fn obs_len(&self) -> usize {
        self.batch.template().obs().len()
    }

    /// The number of worlds.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }

    /// Number of moves (the size of each world's `Discrete` action space).
    #[getter]
    fn n_actions(&self) -> usize {
        self.batch.template().n_actions()
    }

    /// The scenario's name.
    #[getter]
    fn scenario_name(&self) -> String {
        self.batch.template().world().scenario().name.clone()
    }

    /// The scenario's `t_max`, ticks.
    #[getter]
    fn t_max(&self) -> u32 {
        self.batch.template().world().scenario().t_max
    }

    /// Resets world `i` with `seeds[i]` and writes the first observations
    /// and flags into the buffers.
    #[allow(clippy::too_many_arguments)]
    fn reset(
        &mut self,
        py: Python<'_>,
        seeds: PyReadonlyArray1<'_, u64>,
        obs: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        terminated: &Bound<'_, PyAny>,
        truncated: &Bound<'_, PyAny>,
        visible: &Bound<'_, PyAny>,
        occluded: &Bound<'_, PyAny>,
        collided: &Bound<'_, PyAny>,
        distance_m: &Bound<'_, PyAny>,
        detected: &Bound<'_, PyAny>,
        tick: &Bound<'_, PyAny>,
        action_mask: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let n = self.batch.len();
        let seeds = seeds
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("seeds: {e}")))?;
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!(
                "seeds has {} elements, expected {n} (one per world)",
                seeds.len()
            )));
        }
        let seeds = seeds.to_vec();
        let arrays = Arrays::of([
            obs,
            reward,
            terminated,
            truncated,
            visible,
            occluded,
            collided,
            distance_m,
            detected,
            tick,
            action_mask,
        ])?;
        let batch = &mut self.batch;
        let n_actions = batch.template().n_actions();
        let widths = (batch.template().obs().len(), n_actions);
        arrays.with(n, widths, |out| py.detach(|| batch.reset(&seeds, out)))
    }

    /// Steps every world with `actions[i]` (autoresetting those whose last
    /// step ended) and writes the results into the buffers. Raises
    /// `ValueError` before any world moves if an action is out of range.
    ///
    /// With `final_obs` and `final_action_mask` (`n x obs_len` float32 and
    /// `n x n_actions` bool buffers) the autoreset is same-step instead,
    /// Stable-Baselines3's: a world whose step ends writes its last
    /// observation and mask there and starts its next episode at once,
    /// reporting that episode's first observation and mask with the ending
    /// step's reward and flags.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (actions, obs, reward, terminated, truncated, visible, occluded, collided, distance_m, detected, tick, action_mask, final_obs=None, final_action_mask=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, i64>,
        obs: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        terminated: &Bound<'_, PyAny>,
        truncated: &Bound<'_, PyAny>,
        visible: &Bound<'_, PyAny>,
        occluded: &Bound<'_, PyAny>,
        collided: &Bound<'_, PyAny>,
        distance_m: &Bound<'_, PyAny>,
        detected: &Bound<'_, PyAny>,
        tick: &Bound<'_, PyAny>,
        action_mask: &Bound<'_, PyAny>,
        final_obs: Option<&Bound<'_, PyAny>>,
        final_action_mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let n = self.batch.len();
        let actions = actions
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("actions: {e}")))?;
        if actions.len() != n {
            return Err(PyValueError::new_err(format!(
                "actions has {} elements, expected {n} (one per world)",
                actions.len()
            )));
        }
        let arrays = Arrays::of([
            obs,
            reward,
            terminated,
            truncated,
            visible,
            occluded,
            collided,
            distance_m,
            detected,
            tick,
            action_mask,
        ])?;
        let n_actions = self.batch.template().n_actions();
        let obs_len = self.batch.template().obs().len();
        let finals = match (final_obs, final_action_mask) {
            (Some(o), Some(m)) => Some((
                buffer::<f32, numpy::Ix2>(o, "final_obs", "float32", "(num_envs, obs_len)")?,
                buffer::<bool, numpy::Ix2>(
                    m,
                    "final_action_mask",
                    "bool",
                    "(num_envs, n_actions)",
                )?,
            )),
            (None, None) => None,
            _ => {
                return Err(PyValueError::new_err(
                    "same-step autoreset needs both final_obs and final_action_mask",
                ))
            }
        };
        let mut rw = match finals {
            Some((o, m)) => Some((
                slice_mut!(o, "final_obs", n * obs_len),
                slice_mut!(m, "final_action_mask", n * n_actions),
            )),
            None => None,
        };
        let last = match rw.as_mut() {
            Some((o, m)) => Some(Finals {
                obs: as_mut(o, "final_obs")?,
                action_mask: as_mut(m, "final_action_mask")?,
            }),
            None => None,
        };
        let batch = &mut self.batch;
        arrays
            .with(n, (obs_len, n_actions), |out| {
                py.detach(|| batch.step(actions, out, last))
            })?
            .map_err(|(i, e)| PyValueError::new_err(format!("world {i}: {e}")))
    }

    /// The top-down frame of world `index` (`side` x `side` x 3 bytes).
    #[pyo3(signature = (index, side=crate::render::DEFAULT_SIDE_PX))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        side: usize,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        let e = self.batch.episodes.get(index).ok_or_else(|| {
            PyValueError::new_err(format!("no world {index}: there are {}", self.batch.len()))
        })?;
        crate::env::frame_array(py, e, side)
    }
}
