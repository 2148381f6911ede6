"""The tfdqn urban world as Gymnasium environments.

Importing the package registers one environment per shipped scenario,
``tfdqn/<scenario>-v0`` (``tfdqn/paper-n3-v0``, ``tfdqn/urban-hard-v0``, ...),
each with a native vector environment as its ``vector_entry_point``::

    import gymnasium as gym
    import tfdqn

    env = gym.make("tfdqn/paper-n3-v0", render_mode="rgb_array")
    envs = gym.make_vec("tfdqn/paper-n3-v0", num_envs=256,
                        vectorization_mode="vector_entry_point")
    env = tfdqn.make("my-scenario.toml")      # any scenario file

and policy blobs both ways::

    policy = tfdqn.Policy("policies/paper-n3.tfdqn")
    obs, info = env.reset(seed=7)
    action = policy.act(obs, info["action_mask"])   # the network, shielded
    action = policy.decide(env)                     # the whole decide path
    figures = tfdqn.evaluate(policy, "paper-n3", episodes=100, seed=0)
    tfdqn.export_torch(q_net, "paper-n3", "mine.tfdqn", steps=100_000)

The world itself runs in Rust (``tfdqn._core``): the observation is the
runtime's encoded observation (by default contract v1: ``OBS_LEN`` features,
id ``OBS_SPEC_ID``; ``contract="v2"`` gives v2's, see :func:`contract`),
the reward is the world's Algorithm 1, and ``reset(seed=s)`` flies episode
seed ``s``: the episode ``tfdqn eval --seed S`` flies as its episode ``k``
has seed ``eval_episode_seed(S, k)``.
"""

from typing import NamedTuple

import gymnasium

from tfdqn._core import (
    FEATURE_LIMIT,
    FEATURE_NAMES,
    OBS_LEN,
    OBS_SPEC,
    OBS_SPEC_ID,
    eval_episode_seed,
    scenarios,
    training_episode_seed,
)
from tfdqn.env import TfdqnEnv
from tfdqn.export import export_torch
from tfdqn.policy import Policy, evaluate
from tfdqn.vector import TfdqnVectorEnv

__all__ = [
    "Contract",
    "FEATURE_LIMIT",
    "FEATURE_NAMES",
    "OBS_LEN",
    "OBS_SPEC",
    "OBS_SPEC_ID",
    "Policy",
    "TfdqnEnv",
    "TfdqnVectorEnv",
    "contract",
    "env_id",
    "eval_episode_seed",
    "evaluate",
    "export_torch",
    "make",
    "make_vec",
    "sb3_vec_env",
    "scenarios",
    "training_episode_seed",
]


class Contract(NamedTuple):
    """An observation contract: its name, length, hashed id (the one a blob
    stores), spec text and feature names."""

    name: str
    obs_len: int
    id: int
    spec: str
    feature_names: list[str]


def contract(name: str) -> Contract:
    """The observation contract ``name``: ``"v1"`` or ``"v2"``."""
    obs_len, id_, spec, names = _core.contract_info(str(name))
    return Contract(str(name), obs_len, id_, spec, list(names))


def env_id(scenario: str) -> str:
    """The Gymnasium id of a shipped scenario: ``tfdqn/<scenario>-v0``."""
    return f"tfdqn/{scenario}-v0"


def make(scenario: str, **kwargs) -> TfdqnEnv:
    """An environment on ``scenario``: a shipped name or a path to a TOML file.

    A bad file raises ``ValueError`` with the loader's message (the file and
    the field at fault). ``kwargs`` go to :class:`TfdqnEnv` (``render_mode``).
    """
    return TfdqnEnv(scenario=str(scenario), **kwargs)


def make_vec(scenario: str, num_envs: int, **kwargs) -> TfdqnVectorEnv:
    """``num_envs`` worlds on ``scenario`` (a shipped name or a TOML path),
    stepped together in Rust; ``kwargs`` go to :class:`TfdqnVectorEnv`."""
    return TfdqnVectorEnv(num_envs=num_envs, scenario=str(scenario), **kwargs)


def sb3_vec_env(scenario: str, n_envs: int = 8, **kwargs):
    """``n_envs`` worlds on ``scenario`` as a Stable-Baselines3 ``VecEnv``,
    stepped together in Rust (:mod:`tfdqn.sb3`, which needs SB3 installed;
    nothing else in tfdqn does)."""
    from tfdqn.sb3 import sb3_vec_env as make_sb3

    return make_sb3(scenario, n_envs, **kwargs)


def _register() -> None:
    for name in scenarios():
        id_ = env_id(name)
        if id_ in gymnasium.registry:
            continue
        gymnasium.register(
            id=id_,
            entry_point="tfdqn.env:TfdqnEnv",
            vector_entry_point="tfdqn.vector:TfdqnVectorEnv",
            kwargs={"scenario": name},
        )


_register()
