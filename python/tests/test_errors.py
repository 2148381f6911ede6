"""Bad input raises a Python exception naming the cause; nothing panics."""

import subprocess

import numpy as np
import pytest

import tfdqn
from scenario_files import scenario_text, with_field


def test_an_action_out_of_range_names_the_moves():
    env = tfdqn.make("paper-n3")
    env.reset(seed=0)
    for bad in (6, -1, 2**40):
        with pytest.raises(ValueError, match=rf"action {bad} is not a move of this scenario \(it has 6: 0..=5\)"):
            env.step(bad)
    # A refused action leaves the world as it was.
    a = tfdqn.make("paper-n3")
    a.reset(seed=0)
    assert np.array_equal(env.step(2)[0], a.step(2)[0])


@pytest.mark.parametrize("bad", [1.0, True, "1", [1], np.array([1, 2]), None])
def test_an_action_that_is_not_an_integer_is_a_type_error(bad):
    env = tfdqn.make("paper-n3")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="action must be an integer"):
        env.step(bad)


def test_a_step_after_the_end_needs_a_reset(short_scenario):
    env = tfdqn.make(short_scenario)
    env.reset(seed=0)
    up = env.action_names.index("up")
    for _ in range(6):
        env.step(up)
    with pytest.raises(ValueError, match=r"the episode is over .*call reset\(\) first"):
        env.step(up)
    env.reset(seed=0)
    env.step(up)


def test_vector_actions_of_the_wrong_shape_or_type():
    envs = tfdqn.make_vec("paper-n3", num_envs=4)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions has shape \(3,\), expected \(4,\)"):
        envs.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match=r"actions has shape \(4, 1\)"):
        envs.step(np.zeros((4, 1), dtype=np.int64))
    with pytest.raises(TypeError, match="integer move indices, got dtype float64"):
        envs.step(np.zeros(4))


def test_a_bad_vector_action_moves_no_world():
    envs = tfdqn.make_vec("paper-n3", num_envs=4)
    ref = tfdqn.make_vec("paper-n3", num_envs=4)
    envs.reset(seed=0)
    ref.reset(seed=0)
    with pytest.raises(ValueError, match=r"world 3: action 6 is not a move of this scenario"):
        envs.step(np.array([0, 1, 2, 6]))
    assert np.array_equal(envs.step([0, 1, 2, 3])[0], ref.step([0, 1, 2, 3])[0])


def test_the_core_checks_buffer_lengths_and_seeds():
    core = tfdqn._core.VecEnv("paper-n3", 2)
    bufs = [
        np.zeros((2, 41), np.float32),
        np.zeros(2),
        *[np.zeros(2, bool) for _ in range(5)],
        np.zeros(2),
        np.zeros(2, bool),
        np.zeros(2, np.uint32),
        np.zeros((2, 6), bool),
    ]
    with pytest.raises(ValueError, match="seeds has 3 elements, expected 2"):
        core.reset(np.zeros(3, np.uint64), *bufs)
    short = [np.zeros((1, 41), np.float32), *bufs[1:]]
    with pytest.raises(ValueError, match=r"obs has 41 elements, expected 82"):
        core.reset(np.zeros(2, np.uint64), *short)
    with pytest.raises(TypeError):
        core.step(np.zeros(2, np.float64), *bufs)
    with pytest.raises(ValueError, match="action_mask has 10 elements, expected 12"):
        core.reset(np.zeros(2, np.uint64), *bufs[:-1], np.zeros((2, 5), bool))
    with pytest.raises(ValueError, match="needs both final_obs and final_action_mask"):
        core.step(np.zeros(2, np.int64), *bufs, np.zeros((2, 41), np.float32))
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        tfdqn._core.VecEnv("paper-n3", 0)
    with pytest.raises(ValueError, match="no world 5: there are 2"):
        core.render(5)
    with pytest.raises(ValueError, match="frame side 0 px is out of range"):
        core.render(0, 0)


def test_seeds_must_be_u64():
    env = tfdqn.make("paper-n3")
    with pytest.raises(ValueError, match="out of range"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed must be an integer"):
        env.reset(seed=1.5)
    envs = tfdqn.make_vec("paper-n3", num_envs=2)
    with pytest.raises(ValueError, match="3 seeds for 2 worlds"):
        envs.reset(seed=[1, 2, 3])


def cli_error(tfdqn_bin, scenario) -> str:
    p = subprocess.run(
        [tfdqn_bin, "eval", "--scenario", scenario, "--policy", "greedy", "--episodes", "1"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 1 and "panicked" not in p.stderr
    return p.stderr


def bad_files(tmp_path):
    """(path, a part of the expected message) for broken scenario files."""
    cases = {
        "not-toml.toml": ("side_m = [", "TOML parse error at line 1"),
        "t_max-zero.toml": (with_field(scenario_text(), "t_max", "0"), "field `episode.t_max`: 0 is out of range"),
        "negative-side.toml": (with_field(scenario_text(), "side_m", "-5.0"), "field `arena.side_m`: -5 is out of range"),
        "unknown-field.toml": (scenario_text() + "\nwind_m_s = 3.0\n", "unknown field `wind_m_s`"),
    }
    for name, (text, expected) in cases.items():
        (tmp_path / name).write_text(text)
        yield str(tmp_path / name), expected
    yield str(tmp_path / "missing.toml"), "no such file, and not a shipped scenario"
    yield "paper-n9", "no such file, and not a shipped scenario (those are: "
    yield str(tmp_path), "is not a regular file"  # a folder


def test_bad_scenario_files_raise_the_loaders_text(tfdqn_bin, tmp_path):
    for path, expected in bad_files(tmp_path):
        for make in (tfdqn.make, lambda p: tfdqn.make_vec(p, num_envs=2)):
            with pytest.raises(ValueError) as e:
                make(path)
            msg = str(e.value)
            assert expected in msg, (path, msg)
            assert path in msg, (path, msg)
            # The CLI prints the same loader error in its chain.
            assert msg in cli_error(tfdqn_bin, path), (path, msg)


def test_unsupported_render_mode():
    with pytest.raises(ValueError, match="render_mode 'human' is not supported"):
        tfdqn.make("paper-n3", render_mode="human")
    with pytest.raises(ValueError, match="unknown reset options"):
        tfdqn.make("paper-n3").reset(options={"x": 1})


def test_step_before_reset_or_after_close_raises():
    from gymnasium.error import ClosedEnvironmentError, ResetNeeded

    env = tfdqn.make("paper-n3")
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        env.step(0)
    env.reset(seed=0)
    env.step(0)
    env.close()
    with pytest.raises(ClosedEnvironmentError):
        env.step(0)
    with pytest.raises(ClosedEnvironmentError):
        env.reset(seed=0)
    envs = tfdqn.make_vec("paper-n3", num_envs=2)
    with pytest.raises(ResetNeeded):
        envs.step(np.zeros(2, dtype=np.int64))
    envs.reset(seed=0)
    envs.step(np.zeros(2, dtype=np.int64))
    envs.close()
    with pytest.raises(ClosedEnvironmentError):
        envs.step(np.zeros(2, dtype=np.int64))


def test_numpy_integer_seeds_are_seeds():
    for seed in (np.int64(7), np.uint32(7), np.uint64(7)):
        a, b = tfdqn.make("paper-n3"), tfdqn.make("paper-n3")
        assert np.array_equal(a.reset(seed=seed)[0], b.reset(seed=7)[0])
        va, vb = tfdqn.make_vec("paper-n3", num_envs=2), tfdqn.make_vec("paper-n3", num_envs=2)
        assert np.array_equal(va.reset(seed=seed)[0], vb.reset(seed=7)[0])


@pytest.mark.parametrize("n", [10**9, 2**63, 2**64 + 1])
def test_a_vector_env_too_large_is_refused_before_any_allocation(n):
    with pytest.raises(ValueError, match="MAX_NUM_ENVS"):
        tfdqn.make_vec("paper-n3", num_envs=n)
    # The extension refuses it too, for a caller that skips the wrapper.
    if n < 2**64:
        with pytest.raises(ValueError, match="MAX_NUM_ENVS"):
            tfdqn._core.VecEnv("paper-n3", n)


def test_a_buffer_of_the_wrong_dtype_says_what_it_wants():
    envs = tfdqn.make_vec("paper-n3", num_envs=2)
    buffers = list(envs._buffers)
    buffers[1] = np.zeros(2, dtype=np.float32)  # reward must be float64
    with pytest.raises(
        TypeError,
        match=r"reward must be a numpy array of float64 with shape \(num_envs,\), got an array of float32 with shape \(2,\)",
    ):
        envs._core.reset(np.zeros(2, dtype=np.uint64), *buffers)
    buffers[1] = [0.0, 0.0]
    with pytest.raises(TypeError, match=r"reward must be a numpy array of float64 .*got a list"):
        envs._core.reset(np.zeros(2, dtype=np.uint64), *buffers)
