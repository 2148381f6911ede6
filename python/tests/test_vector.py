"""The native vector env: Gymnasium's next-step autoreset, the same
episodes as the single env, and `make_vec` through `vector_entry_point`."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import tfdqn
from tfdqn import _core
from tfdqn.vector import INFO_KEYS


def test_make_vec_uses_the_native_vector_env():
    envs = gymnasium.make_vec("tfdqn/paper-n3-v0", num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, tfdqn.TfdqnVectorEnv)
    assert envs.num_envs == 8
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.single_action_space == gymnasium.spaces.Discrete(6)
    assert envs.action_space == gymnasium.spaces.MultiDiscrete([6] * 8)
    assert envs.observation_space.shape == (8, tfdqn.OBS_LEN)
    assert envs.unwrapped.spec_id == tfdqn.OBS_SPEC_ID
    obs, infos = envs.reset(seed=0)
    assert obs.shape == (8, 41) and obs.dtype == np.float32
    assert obs in envs.observation_space
    obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == (8,)
    for key in INFO_KEYS:
        shape = (8, 6) if key == "action_mask" else (8,)
        assert infos[key].shape == shape and infos["_" + key].all()


def info_values(info, i=None):
    """The info's values, world `i`'s of a vector env's, as plain values
    (the action mask as a tuple of bools) so that they compare with `==`."""
    pick = (lambda v: v) if i is None else (lambda v: v[i])
    return tuple(tuple(pick(info[k]).tolist()) if k == "action_mask" else pick(info[k]).item() if i is not None
                 else info[k] for k in INFO_KEYS)


def single_episode_trace(scenario, seed, actions):
    """(obs, reward, terminated, truncated, info values) per step of one env."""
    env = tfdqn.make(scenario)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info_values(info))]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info_values(info)))
        if term or trunc:
            break
    return out


def test_next_step_autoreset(short_scenario):
    n = 4
    envs = tfdqn.make_vec(short_scenario, num_envs=n)
    single = tfdqn.make(short_scenario)
    up = single.action_names.index("up")
    obs, _ = envs.reset(seed=[10, 20, 30, 40])
    for i, s in enumerate([10, 20, 30, 40]):
        assert np.array_equal(obs[i], single.reset(seed=s)[0])
    for t in range(1, 7):
        obs, rew, term, trunc, _ = envs.step(np.full(n, up))
        assert not term.any()
        assert trunc.all() == (t == 6) and trunc.any() == (t == 6)
    # The next step ignores the actions (even ones out of range), starts each
    # world's next episode, seeded derive_seed(s, 1), and reports its first
    # observation with reward 0 and no flags.
    obs, rew, term, trunc, infos = envs.step(np.array([99, -1, 0, 5]))
    assert not term.any() and not trunc.any() and (rew == 0).all()
    for i, s in enumerate([10, 20, 30, 40]):
        first, _ = single.reset(seed=_core.derive_seed(s, 1))
        assert np.array_equal(obs[i], first)
    # And the world then flies that episode: an out-of-range action is refused again.
    with pytest.raises(ValueError, match="world 0: action 99 is not a move"):
        envs.step(np.array([99, 0, 0, 0]))


def test_vector_worlds_fly_the_single_env_episodes():
    # 3 worlds of paper-n3 with random moves for 1200 steps: more than two
    # 500-tick episodes each (collisions end some early). Every world's
    # stream of steps equals the single env's episodes seeded s,
    # derive_seed(s, 1), derive_seed(s, 2), ..., bit for bit.
    n, steps = 3, 1200
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 6, size=(steps, n))
    envs = tfdqn.make_vec("paper-n3", num_envs=n)
    obs, infos = envs.reset(seed=7)  # worlds get 7, 8, 9
    info = lambda i: info_values(infos, i)
    vec = [[(obs[i].copy(), 0.0, False, False, info(i))] for i in range(n)]
    for t in range(steps):
        obs, rew, term, trunc, infos = envs.step(actions[t])
        for i in range(n):
            vec[i].append((obs[i].copy(), float(rew[i]), bool(term[i]), bool(trunc[i]), info(i)))
    episodes_seen = 0
    for i in range(n):
        stream, t, restart = vec[i], 0, 0
        while t < len(stream) - 1:
            seed = 7 + i if restart == 0 else _core.derive_seed(7 + i, restart)
            # The actions this episode saw: those after its first observation.
            ref = single_episode_trace("paper-n3", seed, actions[t:, i])
            got = stream[t : t + len(ref)]
            for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(got, ref):
                assert o1.tobytes() == o2.tobytes() and r1 == r2 and (te1, tr1) == (te2, tr2)
                assert i1 == i2, (i1, i2)
            if len(got) < len(ref) or not (ref[-1][2] or ref[-1][3]):
                break  # the run stopped inside this episode
            episodes_seen += 1
            # The step after the end is the autoreset step (its action ignored).
            t += len(ref)
            restart += 1
    assert episodes_seen >= 2 * n


def test_copy_false_hands_back_the_buffers_and_copy_true_new_arrays():
    fast = tfdqn.make_vec("paper-n3", num_envs=2, copy=False)
    o1, _ = fast.reset(seed=0)
    o2, *_ = fast.step(np.zeros(2, dtype=np.int64))
    assert o1 is o2
    safe = tfdqn.make_vec("paper-n3", num_envs=2)
    o1, _ = safe.reset(seed=0)
    o2, *_ = safe.step(np.zeros(2, dtype=np.int64))
    assert o1 is not o2 and not np.shares_memory(o1, o2)


def test_any_integer_dtype_and_a_list_are_accepted():
    a = tfdqn.make_vec("paper-n3", num_envs=3)
    b = tfdqn.make_vec("paper-n3", num_envs=3)
    a.reset(seed=4)
    b.reset(seed=4)
    oa, *_ = a.step([1, 2, 3])
    ob, *_ = b.step(np.array([1, 2, 3], dtype=np.uint8))
    assert np.array_equal(oa, ob)


def test_unseeded_reset_is_reproducible_from_the_last_seed():
    envs = tfdqn.make_vec("paper-n3", num_envs=2)
    envs.reset(seed=1)
    o1, _ = envs.reset()
    envs.reset(seed=1)
    o2, _ = envs.reset()
    assert np.array_equal(o1, o2)


def test_render_gives_one_frame_per_world():
    envs = tfdqn.make_vec("paper-n3", num_envs=2, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].shape == (256, 256, 3)
