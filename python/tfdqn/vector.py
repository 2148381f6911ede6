"""N worlds stepped together in Rust as a ``gymnasium.vector.VectorEnv``."""

from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError, ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from tfdqn import _core
from tfdqn._spaces import RENDER_FPS, draw_seeds, observation_space, seed_u64

# The per-world flags and figures in `infos`, in `_core.VecEnv`'s order
# (after obs, reward, terminated, truncated).
INFO_KEYS = ("visible", "occluded", "collided", "distance_m", "detected", "tick", "action_mask")


class StepBuffers(NamedTuple):
    """The arrays `_core.VecEnv` resets and steps into, allocated once:
    ``arrays`` is what its ``reset`` and ``step`` take, in their order."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, np.ndarray]

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        return (self.obs, self.reward, self.terminated, self.truncated, *(self.info[k] for k in INFO_KEYS))


def step_buffers(core) -> StepBuffers:
    """Zeroed buffers for the worlds of ``core`` (a ``_core.VecEnv``), one
    row each, at its observation's and action set's widths."""
    n = core.num_envs
    return StepBuffers(
        obs=np.zeros((n, core.obs_len), dtype=np.float32),
        reward=np.zeros(n, dtype=np.float64),
        terminated=np.zeros(n, dtype=np.bool_),
        truncated=np.zeros(n, dtype=np.bool_),
        info={
            "visible": np.zeros(n, dtype=np.bool_),
            "occluded": np.zeros(n, dtype=np.bool_),
            "collided": np.zeros(n, dtype=np.bool_),
            "distance_m": np.zeros(n, dtype=np.float64),
            "detected": np.zeros(n, dtype=np.bool_),
            "tick": np.zeros(n, dtype=np.uint32),
            "action_mask": np.zeros((n, core.n_actions), dtype=np.bool_),
        },
    )


class TfdqnVectorEnv(VectorEnv):
    """``num_envs`` worlds on one scenario, stepped in Rust with the GIL
    released, writing into arrays allocated once here.

    Autoreset is Gymnasium 1.x's next-step mode
    (``metadata["autoreset_mode"]``): the step on which world ``i`` ends
    reports ``terminated[i]`` or ``truncated[i]``; on its next step the
    action is ignored, the world starts a new episode, and that step returns
    the new episode's first observation with reward 0 and both flags false.

    Seeds: ``reset(seed=s)`` gives world ``i`` episode seed ``s + i`` (as
    Gymnasium's own vector envs seed their copies, and seeds the env's
    generator, which a later ``reset()`` draws from), a list gives each world
    its own; after that, world ``i`` reset with seed ``s_i`` flies
    ``derive_seed(s_i, 1)``, ``derive_seed(s_i, 2)``, ... on its autoresets,
    so a run is reproduced by its reset seeds alone.

    ``infos`` holds, per world, what the single env's ``info`` does:
    ``visible``, ``occluded``, ``collided``, ``distance_m``, ``detected``,
    ``tick`` and ``action_mask`` (``num_envs x n_actions``: the moves the
    shield allows each world now), each with its Gymnasium ``_key`` mask,
    all true. With
    ``copy=False`` the returned arrays are the internal buffers, overwritten
    by the next step (faster; keep a copy of what you store).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str = "paper-n3",
        render_mode: str | None = None,
        render_side: int = 256,
        copy: bool = True,
        contract: str = "v1",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported: give one of {self.metadata['render_modes']} or None"
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an integer, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if num_envs > _core.MAX_NUM_ENVS:
            raise ValueError(
                f"num_envs {num_envs} is more than {_core.MAX_NUM_ENVS} worlds (MAX_NUM_ENVS): run several vector envs for more"
            )
        self._needs_reset = True
        self._closed = False
        self._core = _core.VecEnv(str(scenario), int(num_envs), str(contract))
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.render_side = int(render_side)
        self.copy = bool(copy)
        self.contract: str = str(contract)
        self.spec_id: int = _core.contract_info(self.contract)[1]
        self.scenario_name: str = self._core.scenario_name
        self.t_max: int = self._core.t_max
        self.single_observation_space = observation_space(self._core.obs_len)
        self.single_action_space = spaces.Discrete(self._core.n_actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        n = self.num_envs
        b = step_buffers(self._core)
        self._obs, self._reward, self._terminated, self._truncated, self._info = b
        self._buffers = b.arrays
        self._mask = np.ones(n, dtype=np.bool_)
        self._actions = np.zeros(n, dtype=np.int64)

    def _seeds(self, seed) -> np.ndarray:
        if seed is None:
            return draw_seeds(self.np_random, self.num_envs)
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"{len(seed)} seeds for {self.num_envs} worlds: give one per world")
            return np.array([seed_u64(s) for s in seed], dtype=np.uint64)
        base = seed_u64(seed)
        return np.array([(base + i) % 2**64 for i in range(self.num_envs)], dtype=np.uint64)

    def _infos(self) -> dict[str, np.ndarray]:
        infos = {}
        for k, v in self._info.items():
            infos[k] = v.copy() if self.copy else v
            infos["_" + k] = self._mask.copy() if self.copy else self._mask
        return infos

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: this environment takes none")
        if self._closed:
            raise ClosedEnvironmentError("this vector env is closed: make a new one")
        seeds = self._seeds(seed) if seed is not None else None
        # Gymnasium seeds the vector env's generator from a Python int only
        # (a numpy integer, already checked by `_seeds`, becomes one).
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        if seeds is None:
            seeds = self._seeds(None)
        self._core.reset(seeds, *self._buffers)
        self._needs_reset = False
        obs = self._obs.copy() if self.copy else self._obs
        return obs, self._infos()

    def step(self, actions):
        if self._closed:
            raise ClosedEnvironmentError("this vector env is closed: make a new one")
        if self._needs_reset:
            raise ResetNeeded("call reset() before step()")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions has shape {actions.shape}, expected ({self.num_envs},): one move per world")
        if not np.issubdtype(actions.dtype, np.integer):
            raise TypeError(f"actions must be integer move indices, got dtype {actions.dtype}")
        if actions.dtype == np.int64 and actions.flags.c_contiguous:
            a = actions
        else:
            # Out-of-range unsigned values would wrap in a cast; Rust names
            # the bad index, so clip them to one past the largest i64.
            if actions.dtype == np.uint64:
                actions = np.minimum(actions, np.iinfo(np.int64).max)
            a = self._actions
            a[:] = actions
        self._core.step(a, *self._buffers)
        if self.copy:
            return (
                self._obs.copy(),
                self._reward.copy(),
                self._terminated.copy(),
                self._truncated.copy(),
                self._infos(),
            )
        return self._obs, self._reward, self._terminated, self._truncated, self._infos()

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode == "rgb_array":
            return tuple(self._core.render(i, self.render_side) for i in range(self.num_envs))
        return None

    def close(self, **kwargs):
        """Marks the env closed: a later ``reset()`` or ``step()`` raises."""
        self._closed = True
        super().close(**kwargs)
