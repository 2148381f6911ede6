"""Gymnasium's own checker on every registered environment."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tfdqn

IDS = [tfdqn.env_id(name) for name in tfdqn.scenarios()]


def test_every_shipped_scenario_is_registered():
    assert len(IDS) >= 6
    for id_ in IDS:
        spec = gymnasium.spec(id_)
        assert spec.entry_point == "tfdqn.env:TfdqnEnv"
        assert spec.vector_entry_point == "tfdqn.vector:TfdqnVectorEnv"
    assert "tfdqn/paper-n3-v0" in IDS and "tfdqn/urban-hard-v0" in IDS


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_a_warning(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    # Every warning the checker would log fails the test.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_and_contract(env_id):
    env = gymnasium.make(env_id)
    u = env.unwrapped
    assert u.spec_id == tfdqn.OBS_SPEC_ID
    assert env.observation_space.shape == (tfdqn.OBS_LEN,) == (41,)
    assert env.observation_space.dtype == np.float32
    assert isinstance(env.action_space, gymnasium.spaces.Discrete)
    assert env.action_space.n == len(u.action_names) >= 2
    assert len(tfdqn.FEATURE_NAMES) == tfdqn.OBS_LEN
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (41,)
    assert set(info) >= {"visible", "occluded", "collided", "distance_m"}


def test_render_is_a_top_down_frame():
    env = gymnasium.make("tfdqn/paper-n3-v0", render_mode="rgb_array")
    env.reset(seed=0)
    up = env.unwrapped.action_names.index("up")

    def pixels(frame, rgb):
        return int((frame == rgb).all(axis=-1).sum())

    first = env.render()
    assert first.shape == (256, 256, 3) and first.dtype == np.uint8
    # The UAV (blue) starts over the target (red, hidden under it); the
    # target drives on while the UAV climbs, and shows.
    assert pixels(first, (30, 70, 220)) > 0
    for _ in range(5):
        env.step(up)
    later = env.render()
    assert pixels(later, (220, 30, 30)) > pixels(first, (220, 30, 30))
    assert env.unwrapped.render_side == 256 and tfdqn.make("paper-n3", render_mode="rgb_array", render_side=64).render().shape == (64, 64, 3)


def test_an_episode_ends_at_t_max(short_scenario):
    env = tfdqn.make(short_scenario)
    env.reset(seed=1)
    up = env.action_names.index("up")  # climbing never enters a building
    flags = [env.step(up)[2:4] for _ in range(6)]
    assert flags[:5] == [(False, False)] * 5
    assert flags[5] == (False, True)
