"""The spaces every tfdqn environment shares, and the checks on what
Python hands to the Rust side."""

import numpy as np
from gymnasium import spaces

from tfdqn import _core

# A tick is one move; the replay page plays episodes at 10 ticks a second.
RENDER_FPS = 10


def observation_space(obs_len: int = _core.OBS_LEN) -> spaces.Box:
    """The runtime's observation: ``obs_len`` float32 features (its
    contract's), each clamped to ``[-FEATURE_LIMIT, FEATURE_LIMIT]`` by the
    encoder."""
    limit = np.float32(_core.FEATURE_LIMIT)
    return spaces.Box(low=-limit, high=limit, shape=(obs_len,), dtype=np.float32)


def action_index(action) -> int:
    """``action`` as a Python int: an int, a numpy integer or a 0-d integer
    array. Anything else (a float, a bool, a vector) raises ``TypeError``;
    the range is checked in Rust, which names the scenario's moves."""
    if isinstance(action, np.ndarray) and action.shape == ():
        action = action[()]
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise TypeError(f"action must be an integer move index, got {action!r}")
    return int(action)


def seed_u64(seed) -> int:
    """A non-negative integer seed that fits the world's 64-bit seeds."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {seed!r}")
    seed = int(seed)
    if not 0 <= seed < 2**64:
        raise ValueError(f"seed {seed} is out of range 0..2**64")
    return seed


def draw_seeds(np_random: np.random.Generator, n: int) -> np.ndarray:
    """``n`` episode seeds drawn from the environment's generator."""
    return np_random.integers(0, 2**64, size=n, dtype=np.uint64, endpoint=False)
