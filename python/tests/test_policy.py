"""Blobs in Python: `tfdqn.Policy` flies a shipped blob as `tfdqn eval` does,
`tfdqn.evaluate` returns the CLI's JSON, and the environments' action mask is
the shield's."""

import json
import subprocess

import gymnasium
import numpy as np
import pytest

import tfdqn
from scenario_files import ROOT

V1_BLOB = ROOT / "policies" / "paper-n3.tfdqn"
# Contract v2, trained under the multicopter: own motion and the belief.
V2_BLOB = ROOT / "policies" / "experiments" / "paper-n5-multicopter-v2.tfdqn"


def cli_eval(tfdqn_bin, tmp_path, *args) -> dict:
    out = tmp_path / "eval.json"
    subprocess.run(
        [tfdqn_bin, "eval", *map(str, args), "--quiet", "--json", out],
        check=True,
        capture_output=True,
    )
    return json.loads(out.read_text())


@pytest.mark.parametrize(
    "policy, scenario, cli_flags, kwargs",
    [
        (V1_BLOB, "paper-n3", [], {}),
        (V1_BLOB, "paper-n3", ["--no-sweep"], {"search": "off"}),
        (V1_BLOB, "paper-n5", ["--belief-sweep", "--force"], {"search": "belief", "force": True}),
        (V2_BLOB, "paper-n5-multicopter", [], {}),
        (V1_BLOB, "paper-n3", ["--dynamics", "windy"], {"dynamics": "windy"}),
        ("greedy", "urban-hard", [], {}),
        ("oracle", "paper-n5-multicopter", [], {}),
    ],
)
def test_evaluate_returns_the_clis_json(tfdqn_bin, tmp_path, policy, scenario, cli_flags, kwargs):
    cli = cli_eval(tfdqn_bin, tmp_path, "--scenario", scenario, "--policy", policy, "--episodes", 3, "--seed", 4,
                   *cli_flags)
    search = kwargs.pop("search", "grid")
    flown = tfdqn.Policy(policy, search=search) if str(policy).endswith(".tfdqn") else policy
    figures = tfdqn.evaluate(flown, scenario, episodes=3, seed=4, jobs=2, **kwargs)
    assert figures == cli
    assert figures["episodes"] == 3


def fly(policy: tfdqn.Policy, env, episode_seed: int) -> tuple[int, dict]:
    """One episode flown by `decide`; its visible steps and shield counters."""
    env.reset(seed=episode_seed)
    visible = 0
    while True:
        _, _, terminated, truncated, info = env.step(policy.decide(env))
        visible += info["visible"]
        if terminated or truncated:
            return visible, policy.shield_counters()


@pytest.mark.parametrize("blob, scenario", [(V1_BLOB, "paper-n3"), (V2_BLOB, "paper-n5-multicopter")])
def test_decide_flies_each_episode_as_eval_does(tfdqn_bin, tmp_path, blob, scenario):
    cli = cli_eval(tfdqn_bin, tmp_path, "--scenario", scenario, "--policy", blob, "--episodes", 3, "--seed", 9)
    policy = tfdqn.Policy(blob)
    # Through Gymnasium's wrappers, as a user gets the env.
    env = gymnasium.make(tfdqn.env_id(scenario))
    flown = [fly(policy, env, tfdqn.eval_episode_seed(9, k)) for k in range(3)]
    assert [v for v, _ in flown] == cli["per_episode"]["visible_steps"]
    interventions = np.mean([c["interventions"] for _, c in flown])
    assert interventions == pytest.approx(cli["avg_shield_interventions"])


def test_a_policy_follows_a_new_episode_and_refuses_a_tick_twice():
    policy = tfdqn.Policy(V1_BLOB)
    env = tfdqn.make("paper-n3")
    first, _ = fly(policy, env, 21)
    # The same episode again, after another in between: the memory restarts.
    fly(policy, env, 22)
    again, _ = fly(policy, env, 21)
    assert again == first
    env.reset(seed=3)
    policy.decide(env)
    with pytest.raises(ValueError, match="already decided tick 0"):
        policy.decide(env)
    with pytest.raises(TypeError, match="tfdqn environment"):
        policy.decide(object())


def test_act_takes_the_best_allowed_move_of_the_integer_network():
    policy = tfdqn.Policy(V1_BLOB)
    env = tfdqn.make("paper-n3")
    obs, info = env.reset(seed=5)
    masked_somewhere = False
    for _ in range(200):
        mask = info["action_mask"]
        assert mask.dtype == np.bool_ and mask.shape == (env.action_space.n,) and mask.any()
        q = policy.q_values(obs)
        best = int(np.flatnonzero(mask)[np.argmax(q[mask])])
        assert policy.act(obs, mask) == best
        assert policy.act(obs) == int(np.argmax(q))
        masked_somewhere |= not mask.all()
        obs, _, terminated, truncated, info = env.step(policy.act(obs, mask))
        assert not (terminated or truncated)
    # paper-n3's blob climbs to the top level, where the shield masks `up`.
    assert masked_somewhere


def test_the_vector_envs_mask_is_the_single_envs():
    seeds = [11, 12, 13]
    vec = tfdqn.make_vec("paper-n3", 3)
    _, infos = vec.reset(seed=seeds)
    singles = [tfdqn.make("paper-n3") for _ in seeds]
    masks = [env.reset(seed=s)[1]["action_mask"] for env, s in zip(singles, seeds)]
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert infos["action_mask"].shape == (3, vec.single_action_space.n)
        np.testing.assert_array_equal(infos["action_mask"], np.stack(masks))
        actions = rng.integers(0, vec.single_action_space.n, 3)
        _, _, _, _, infos = vec.step(actions)
        masks = [env.step(int(a))[4]["action_mask"] for env, a in zip(singles, actions)]


def test_a_v2_env_observes_what_a_v2_blob_flies_on():
    """A contract v2 environment keeps the vehicle's motion and the belief as
    the runtime's decide path does: the network's choice on its observation
    and mask is the move `decide` flies (its sweep off), tick for tick."""
    policy = tfdqn.Policy(V2_BLOB, search="off")
    assert (policy.contract, policy.obs_len) == ("v2", 60)
    env = tfdqn.make("paper-n5-multicopter", contract="v2")
    assert env.observation_space.shape == (60,) and env.spec_id == tfdqn.contract("v2").id
    obs, info = env.reset(seed=tfdqn.eval_episode_seed(2, 0))
    believed = 0
    for _ in range(300):
        action = policy.decide(env)
        assert policy.act(obs, info["action_mask"]) == action
        believed += obs[tfdqn.contract("v2").feature_names.index("belief_present")] > 0
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
    assert believed > 0, "the belief is in the observation"
    # A v1 observation is refused by a v2 blob, naming the way out.
    v1_obs, _ = tfdqn.make("paper-n5-multicopter").reset(seed=1)
    with pytest.raises(ValueError, match='reads 60 .*contract="v2"'):
        policy.act(v1_obs)
    with pytest.raises(ValueError, match='contract "v3" is not an observation contract'):
        tfdqn.make("paper-n3", contract="v3")


def test_metadata_and_bad_input():
    policy = tfdqn.Policy(V1_BLOB)
    meta = policy.metadata
    assert meta["scenario"] == "paper-n3" and meta["training_steps"] > 0
    assert meta["gate"]["states"] > 0
    with pytest.raises(ValueError, match="cannot load policy .*missing.tfdqn"):
        tfdqn.Policy(ROOT / "missing.tfdqn")
    with pytest.raises(ValueError, match="search 'sideways'"):
        tfdqn.Policy(V1_BLOB, search="sideways")
    obs = np.zeros(41, np.float32)
    with pytest.raises(ValueError, match="action_mask allows no move"):
        policy.act(obs, np.zeros(6, bool))
    with pytest.raises(ValueError, match="action_mask has 5 entries"):
        policy.act(obs, np.ones(5, bool))
    obs[3] = np.nan
    with pytest.raises(ValueError, match=r"obs\[3\] is NaN"):
        policy.act(obs)
    with pytest.raises(ValueError, match="shield=True"):
        tfdqn.evaluate(tfdqn.Policy(V1_BLOB, shield=False), "paper-n3", episodes=1)
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        tfdqn.evaluate("greedy", "paper-n3", episodes=0)
    with pytest.raises(ValueError, match="unknown model `hover`"):
        tfdqn.evaluate("greedy", "paper-n3", episodes=1, dynamics="hover")
    with pytest.raises(ValueError, match="no-such-scenario"):
        tfdqn.evaluate("greedy", "no-such-scenario", episodes=1)
