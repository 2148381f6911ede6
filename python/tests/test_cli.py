"""`reset(seed=...)` flies the episode `tfdqn eval` flies for that seed.

The CLI flies the world's baselines through `world::eval::run_episode`;
here the same baselines (`tfdqn._core.Baseline`) act on the Python
environment's world and every per-episode figure of the CLI's JSON is
compared exactly.
"""

import json
import subprocess

import pytest

import tfdqn
from tfdqn import _core

SEED = 2
EPISODES = 3


def fly(env, policy: _core.Baseline, episode_seed: int) -> dict:
    """One episode through the Python API; the figures `eval` reports."""
    env.reset(seed=episode_seed)
    policy.reset(episode_seed)
    visible = loss = longest = 0
    collided = False
    reward = distance = 0.0
    steps = 0
    while True:
        _, r, terminated, truncated, info = env.step(policy.act(env._core))
        steps += 1
        reward += r
        distance += info["distance_m"]
        collided |= info["collided"]
        if info["visible"]:
            visible += 1
            loss = 0
        else:
            loss += 1
            longest = max(longest, loss)
        if terminated or truncated:
            assert steps <= env.t_max
            return {
                "visible_steps": visible,
                "longest_loss": longest,
                "collided": collided,
                "reward": reward,
                "avg_distance": distance / steps,
                "truncated_at_t_max": truncated and steps == env.t_max,
                "terminated": terminated,
            }


def cli_eval(tfdqn_bin, tmp_path, scenario: str, policy: str) -> dict:
    out = tmp_path / f"{scenario}-{policy}.json"
    subprocess.run(
        [tfdqn_bin, "eval", "--scenario", scenario, "--policy", policy, "--episodes", str(EPISODES),
         "--seed", str(SEED), "--jobs", "1", "--quiet", "--json", out],
        check=True,
        capture_output=True,
    )
    return json.loads(out.read_text())


@pytest.mark.parametrize("policy", ["greedy", "random"])
@pytest.mark.parametrize("scenario", ["paper-n3", "paper-n5", "paper-n7", "urban-hard"])
def test_episodes_match_the_cli(tfdqn_bin, tmp_path, scenario, policy):
    cli = cli_eval(tfdqn_bin, tmp_path, scenario, policy)
    env = tfdqn.make(scenario)
    baseline = _core.Baseline(policy, SEED)
    ours = [fly(env, baseline, tfdqn.eval_episode_seed(SEED, k)) for k in range(EPISODES)]
    for key in ("visible_steps", "longest_loss", "collided"):
        assert [e[key] for e in ours] == cli["per_episode"][key], key
    # Means over the episodes, summed in the same order as the CLI: exact.
    assert sum(e["reward"] for e in ours) / EPISODES == cli["avg_reward"]
    assert sum(e["avg_distance"] for e in ours) / EPISODES == cli["avg_distance"]
    assert sum(e["collided"] for e in ours) == cli["collision_episodes"]
    # A collision ends these scenarios' episodes (`terminated`); the rest
    # run to `t_max` (`truncated`).
    for e in ours:
        assert e["terminated"] == e["collided"]
        assert e["truncated_at_t_max"] != e["terminated"]
    if (scenario, policy) == ("paper-n5", "random"):
        # Random moves among paper-n5's buildings crash in these episodes:
        # the collision ending is compared too.
        assert any(cli["per_episode"]["collided"])


def test_the_random_baseline_seed_matters(tfdqn_bin, tmp_path):
    # Guards the comparison above: another policy seed flies other episodes.
    cli = cli_eval(tfdqn_bin, tmp_path, "paper-n3", "random")
    env = tfdqn.make("paper-n3")
    other = _core.Baseline("random", SEED + 1)
    ours = [fly(env, other, tfdqn.eval_episode_seed(SEED, k)) for k in range(EPISODES)]
    assert sum(e["reward"] for e in ours) / EPISODES != cli["avg_reward"]


def test_a_seed_reproduces_an_episode_bit_for_bit():
    def trace(seed):
        env = tfdqn.make("urban-hard")
        obs, _ = env.reset(seed=seed)
        out = [obs.tobytes()]
        for t in range(200):
            obs, r, term, trunc, info = env.step(t % env.action_space.n)
            # The action mask as bytes, so that the traces compare as values.
            flags = sorted((k, v.tobytes() if k == "action_mask" else v) for k, v in info.items())
            out.append((obs.tobytes(), r, term, trunc, tuple(flags)))
            if term or trunc:
                break
        return out

    assert trace(5) == trace(5)
    assert trace(5) != trace(6)
