"""`tfdqn.sb3_vec_env`: Stable-Baselines3 on the native vector env.

The adapter is checked against SB3's own reference, `DummyVecEnv`, over the
same worlds: every observation, reward, done flag and info SB3 reads, step
for step through autoresets. Then SB3's algorithms and wrappers run on it,
and PPO learns."""

import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor, VecNormalize

import tfdqn
from tfdqn import _core
from scenario_files import scenario_text, with_field


class NativeSeeds(gymnasium.Wrapper):
    """A single env that reseeds as the native vector env does (episode
    seed `s`, then `derive_seed(s, 1)`, ...) and scales the reward as the
    adapter does by default: what the adapter must equal under DummyVecEnv."""

    def __init__(self, env):
        super().__init__(env)
        self.first = None
        self.restarts = 0

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.first, self.restarts = seed, 0
            return self.env.reset(seed=seed)
        self.restarts += 1
        return self.env.reset(seed=_core.derive_seed(self.first, self.restarts))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, float(np.clip(reward * 1e-3, -0.1, 0.1)), terminated, truncated, info


@pytest.mark.parametrize("t_max", [6, 40])
def test_the_adapter_equals_sb3s_dummy_vec_env(tmp_path, t_max):
    scenario = tmp_path / "s.toml"
    scenario.write_text(with_field(scenario_text(), "t_max", str(t_max)))
    n = 4
    ours = tfdqn.sb3_vec_env(scenario, n)
    reference = DummyVecEnv([lambda: NativeSeeds(tfdqn.make(scenario)) for _ in range(n)])
    for env in (ours, reference):
        env.seed(100)
    obs, ref_obs = ours.reset(), reference.reset()
    np.testing.assert_array_equal(obs, ref_obs)
    rng = np.random.default_rng(1)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(3 * t_max):
        # Random moves without the shield: some episodes end in a building.
        actions = rng.integers(0, ours.action_space.n, n)
        obs, reward, done, infos = ours.step(actions)
        ref_obs, ref_reward, ref_done, ref_infos = reference.step(actions)
        np.testing.assert_array_equal(obs, ref_obs)
        np.testing.assert_array_equal(reward, ref_reward.astype(np.float32))
        np.testing.assert_array_equal(done, ref_done)
        for info, ref in zip(infos, ref_infos):
            assert info["TimeLimit.truncated"] == ref["TimeLimit.truncated"]
            for key in ("visible", "occluded", "collided", "detected", "distance_m", "tick"):
                assert info[key] == ref[key], key
            np.testing.assert_array_equal(info["action_mask"], ref["action_mask"])
            if "terminal_observation" in ref:
                np.testing.assert_array_equal(info["terminal_observation"], ref["terminal_observation"])
                ends["truncated" if ref["TimeLimit.truncated"] else "terminated"] += 1
            else:
                assert "terminal_observation" not in info
    assert ends["truncated"] > 0
    if t_max == 40:
        assert ends["terminated"] > 0, "random moves hit a building within 40 ticks"


def test_sb3s_algorithms_and_wrappers_run_on_it():
    torch.set_num_threads(1)
    env = VecCheckNan(VecNormalize(VecMonitor(tfdqn.sb3_vec_env("tfdqn/paper-n3-v0", 4)), norm_reward=False))
    for algo in (PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu"),
                 DQN("MlpPolicy", env, learning_starts=100, seed=0, device="cpu")):
        algo.learn(1_000)
    mean, _ = evaluate_policy(algo, env, n_eval_episodes=4)
    assert np.isfinite(mean)
    raw = tfdqn.sb3_vec_env("paper-n3", 2)
    assert raw.env_method("action_masks")[0].dtype == np.bool_
    assert raw.get_attr("scenario_name") == ["paper-n3", "paper-n3"]
    assert raw.env_is_wrapped(gymnasium.Wrapper) == [False, False]
    with pytest.raises(AttributeError, match="no method 'jump'"):
        raw.env_method("jump")
    v2 = tfdqn.sb3_vec_env("paper-n5-multicopter", 2, contract="v2")
    assert v2.observation_space.shape == (60,) and v2.reset().shape == (2, 60)
    with pytest.raises(ValueError, match="n_envs must be"):
        tfdqn.sb3_vec_env("paper-n3", 0)
    with pytest.raises(RuntimeError, match="reset"):
        raw.step(np.zeros(2, dtype=np.int64))


def test_the_same_seed_gives_the_same_worlds():
    runs = []
    for _ in range(2):
        env = tfdqn.sb3_vec_env("urban-hard", 3)
        env.seed(7)
        frames = [env.reset()]
        for _ in range(600):
            frames.append(env.step(np.full(3, 2, dtype=np.int64))[0])
        runs.append(np.stack(frames))
    np.testing.assert_array_equal(*runs)


def test_ppo_learns_through_the_adapter_and_its_blob_flies(tmp_path):
    """PPO with SB3's defaults but ReLU (the runtime's activation) and the
    trainer's discount, on the adapter's default reward scaling: its
    exported blob beats random moves by far on held-out episodes."""
    torch.set_num_threads(1)
    env = VecMonitor(tfdqn.sb3_vec_env("paper-n3", 8))
    model = PPO("MlpPolicy", env, seed=0, gamma=0.95, device="cpu",
                policy_kwargs=dict(net_arch=[64, 64], activation_fn=torch.nn.ReLU))
    model.learn(50_000)
    policy = model.policy
    actor = torch.nn.Sequential(*policy.mlp_extractor.policy_net, policy.action_net)
    out = tmp_path / "ppo.tfdqn"
    tfdqn.export_torch(actor, "paper-n3", out, steps=50_000, recipe="sb3 ppo test", allow_low_agreement=True)
    learnt = tfdqn.evaluate(tfdqn.Policy(out), "paper-n3", episodes=10, seed=3)
    random = tfdqn.evaluate("random", "paper-n3", episodes=10, seed=3)
    assert learnt["avg_visible_steps"] > 2 * random["avg_visible_steps"] + 50, (learnt["avg_visible_steps"],
                                                                               random["avg_visible_steps"])
