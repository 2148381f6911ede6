"""One world as a ``gymnasium.Env``."""

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError, ResetNeeded

from tfdqn import _core
from tfdqn._spaces import RENDER_FPS, action_index, draw_seeds, observation_space, seed_u64


class TfdqnEnv(gymnasium.Env):
    """One UAV tracking one target in a tfdqn scenario.

    - observation: the runtime's encoded observation through ``contract``
      (``"v1"``, 41 features, the default; ``"v2"``, 60: v1, the vehicle's
      own motion, the road-map belief of the target and the obstacles'
      nearest wall points, kept as a v2 blob flies them); ``spec_id`` is the
      contract's id, the one every policy blob stores;
    - action: ``Discrete(n)``, the scenario's moves in index order
      (``action_names``);
    - reward: the world's Algorithm 1 reward;
    - ``terminated``: the episode ended on a collision
      (``on_collision = "end"``); ``truncated``: it reached ``t_max``;
    - ``info``: ``visible`` (Algorithm 1's visible branch), ``occluded``,
      ``collided``, ``detected`` (the camera reported the target),
      ``distance_m`` (UAV to target, horizontal, ground truth), ``tick``,
      and ``action_mask``: one bool per move, the moves the runtime's
      shield allows now (the ones a blob flying this world chooses from;
      ``tfdqn.Policy.act(obs, info["action_mask"])``, or a masked learner's
      mask).

    ``reset(seed=s)`` flies episode seed ``s`` (the episode ``tfdqn eval``
    flies for that seed); ``reset()`` without a seed draws the next one from
    the environment's generator.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, scenario: str = "paper-n3", render_mode: str | None = None, render_side: int = 256,
                 contract: str = "v1"):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported: give one of {self.metadata['render_modes']} or None"
            )
        self._core = _core.Env(str(scenario), str(contract))
        self.render_mode = render_mode
        self.render_side = int(render_side)
        self.contract: str = self._core.contract
        self.spec_id: int = _core.contract_info(self.contract)[1]
        self.scenario_name: str = self._core.scenario_name
        self.action_names: list[str] = self._core.action_names
        self.t_max: int = self._core.t_max
        self.observation_space = observation_space(self._core.obs_len)
        self.action_space = spaces.Discrete(self._core.n_actions)
        self._needs_reset = True
        self._closed = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: this environment takes none")
        if self._closed:
            raise ClosedEnvironmentError("this environment is closed: make a new one")
        episode_seed = seed_u64(seed) if seed is not None else None
        # Gymnasium seeds its generator from a Python int only (a numpy
        # integer, already checked by `seed_u64`, becomes one).
        super().reset(seed=episode_seed)
        if episode_seed is None:
            episode_seed = int(draw_seeds(self.np_random, 1)[0])
        first = self._core.reset(episode_seed)
        self._needs_reset = False
        return first

    def step(self, action):
        if self._closed:
            raise ClosedEnvironmentError("this environment is closed: make a new one")
        if self._needs_reset:
            raise ResetNeeded("call reset() before step()")
        return self._core.step(action_index(action))

    def close(self):
        """Marks the environment closed: a later ``reset()`` or ``step()`` raises."""
        self._closed = True
        super().close()

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return self._core.render(self.render_side)
        return None
