"""The native vector env as a Stable-Baselines3 ``VecEnv``.

Stable-Baselines3 runs its own vector-env API, not Gymnasium's: it refuses
a Gymnasium ``VectorEnv``, and wrapping single envs in ``DummyVecEnv``
steps them one Python call at a time. :class:`TfdqnSb3VecEnv` steps every
world in one Rust call, with SB3's semantics:

- same-step autoreset: the step on which world ``i`` ends returns
  ``done[i]``, the next episode's first observation, and the last one in
  ``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]``
  tells a time limit from a collision;
- seeds: ``seed(s)`` (what an algorithm's ``seed=`` calls) gives world ``i``
  episode seed ``s + i`` at the next ``reset()``, as ``DummyVecEnv`` does;
  world ``i`` then flies ``derive_seed(s_i, 1)``, ``derive_seed(s_i, 2)``,
  ... as it autoresets (the native env's rule), so a run repeats bit for
  bit from its seed;
- the reward, scaled: Algorithm 1's raw reward reaches about 1e6 an
  episode, where SB3's defaults do not learn. The default scaling is the
  trainer's (``reward_scale=1e-3``, then clipped to ``reward_clip=0.1``):
  each visible step is worth about 0.1, a collision -0.1. The raw reward is
  ``infos[i]["raw_reward"]``; ``reward_scale=1, reward_clip=0`` gives it
  unchanged. Wrap in ``VecMonitor`` for SB3's episode statistics;
- ``env_method("action_masks")``: the shield's allowed moves per world at
  the observations returned (``sb3_contrib.MaskablePPO`` asks for it);
  ``infos[i]["action_mask"]`` is the step's own, as DummyVecEnv's info is
  (on an ending step, the mask of the terminal observation).
"""

from typing import Any

import numpy as np
from gymnasium import spaces

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(
        "tfdqn.sb3 needs Stable-Baselines3 (pip install stable-baselines3); the rest of tfdqn does not"
    ) from e

from tfdqn import _core
from tfdqn._spaces import observation_space, seed_u64
from tfdqn.vector import INFO_KEYS, step_buffers

# The per-world figures copied into every info dict (the action mask
# goes in as an array of its own).
_INFO_KEYS = tuple(k for k in INFO_KEYS if k != "action_mask")


class TfdqnSb3VecEnv(VecEnv):
    """``n_envs`` worlds on ``scenario`` (a shipped name or a TOML path),
    stepped together in Rust, as an SB3 ``VecEnv``; see the module's text."""

    def __init__(
        self,
        scenario: str = "paper-n3",
        n_envs: int = 8,
        *,
        reward_scale: float = 1e-3,
        reward_clip: float = 0.1,
        render_mode: str | None = None,
        contract: str = "v1",
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or not 1 <= n_envs <= _core.MAX_NUM_ENVS:
            raise ValueError(f"n_envs must be 1 to {_core.MAX_NUM_ENVS}, got {n_envs!r}")
        if not (np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be positive and finite, got {reward_scale!r}")
        if not (np.isfinite(reward_clip) and reward_clip >= 0):
            raise ValueError(f"reward_clip must be >= 0 (0: no clip), got {reward_clip!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} is not supported: give 'rgb_array' or None")
        self._core = _core.VecEnv(str(scenario), int(n_envs), str(contract))
        n, k = int(n_envs), self._core.n_actions
        self.render_mode = render_mode
        self.scenario_name: str = self._core.scenario_name
        self.t_max: int = self._core.t_max
        self.contract: str = str(contract)
        self.spec_id: int = _core.contract_info(self.contract)[1]
        self.reward_scale = float(reward_scale)
        self.reward_clip = float(reward_clip)
        b = step_buffers(self._core)
        self._obs, self._reward, self._terminated, self._truncated, self._info = b
        self._mask = self._info["action_mask"]
        self._buffers = b.arrays
        # Where a world that ends puts its last observation and mask.
        self._final = np.zeros_like(self._obs)
        self._final_mask = np.zeros_like(self._mask)
        self._actions = np.zeros(n, dtype=np.int64)
        # Seeds for worlds reset without one; `seed()` reseeds it too.
        self._rng = np.random.default_rng()
        self._started = False
        super().__init__(n, observation_space(self._core.obs_len), spaces.Discrete(k))

    # -- SB3's VecEnv API ------------------------------------------------

    def seed(self, seed: int | None = None):
        if seed is not None:
            seed = seed_u64(seed)
            self._rng = np.random.default_rng(seed)
        return super().seed(seed)

    def reset(self) -> np.ndarray:
        if any(self._options):
            raise ValueError("this environment takes no reset options")
        drawn = self._rng.integers(0, 2**64, size=self.num_envs, dtype=np.uint64, endpoint=False)
        seeds = np.array(
            [seed_u64(s) % 2**64 if s is not None else int(d) for s, d in zip(self._seeds, drawn)], dtype=np.uint64
        )
        self._core.reset(seeds, *self._buffers)
        self.reset_infos = self._infos()
        self._reset_seeds()
        self._reset_options()
        self._started = True
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions).reshape(-1)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"{actions.size} actions for {self.num_envs} worlds: give one per world")
        if not np.issubdtype(actions.dtype, np.integer):
            raise TypeError(f"actions must be integer move indices, got dtype {actions.dtype}")
        self._actions[:] = np.minimum(actions, np.iinfo(np.int64).max) if actions.dtype == np.uint64 else actions

    def step_wait(self):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        self._core.step(self._actions, *self._buffers, self._final, self._final_mask)
        dones = self._terminated | self._truncated
        reward = self._reward * self.reward_scale
        if self.reward_clip > 0:
            reward = np.clip(reward, -self.reward_clip, self.reward_clip)
        infos = self._infos()
        time_limit = (self._truncated & ~self._terminated).tolist()
        for i, raw in enumerate(self._reward.tolist()):
            infos[i]["raw_reward"] = raw
            infos[i]["TimeLimit.truncated"] = time_limit[i]
        for i in np.flatnonzero(dones):
            # The info of the step that ended, as DummyVecEnv gives it; the
            # next episode's mask is `action_masks()`'.
            infos[i]["terminal_observation"] = self._final[i].copy()
            infos[i]["action_mask"] = self._final_mask[i].copy()
        return self._obs.copy(), reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self._started = False

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"{attr_name}: the worlds of a tfdqn vector env share their settings and take none")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name == "action_masks":
            return [self._mask[i].copy() for i in self._get_indices(indices)]
        raise AttributeError(f"a tfdqn world has no method {method_name!r} (it offers 'action_masks')")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [self._core.render(i) for i in range(self.num_envs)]

    # -- helpers -------------------------------------------------------------

    def action_masks(self) -> np.ndarray:
        """The shield's allowed moves, ``num_envs x n_actions``."""
        return self._mask.copy()

    def _infos(self) -> list[dict[str, Any]]:
        """One info dict per world (SB3's form), built column by column."""
        columns = [self._info[key].tolist() for key in _INFO_KEYS]
        masks = self._mask.copy()
        return [
            {**dict(zip(_INFO_KEYS, row)), "action_mask": mask}
            for row, mask in zip(zip(*columns), masks)
        ]


def sb3_vec_env(scenario: str, n_envs: int = 8, **kwargs) -> TfdqnSb3VecEnv:
    """``n_envs`` worlds on ``scenario`` (a shipped name, a TOML path, or a
    registered id ``tfdqn/<scenario>-v0``) as a Stable-Baselines3 ``VecEnv``;
    ``kwargs`` go to :class:`TfdqnSb3VecEnv` (``reward_scale``,
    ``reward_clip``, ``render_mode``, ``contract``)."""
    scenario = str(scenario)
    if scenario.startswith("tfdqn/") and scenario.endswith("-v0"):
        scenario = scenario[len("tfdqn/") : -len("-v0")]
    return TfdqnSb3VecEnv(scenario, n_envs, **kwargs)
