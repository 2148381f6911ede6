"""Stable-Baselines3 on tfdqn: how fast through the adapter, and whether it learns.

    python python/bench_sb3.py --json docs/results/python/sb3.json

Measures, in one process pinned to one core (torch on one thread):

- ``throughput``: vector steps with random moves, world steps per second,
  through ``tfdqn.sb3_vec_env`` and through SB3's ``DummyVecEnv`` over
  ``gym.make`` envs (what SB3 users write without the adapter), 8 worlds
  each; then SB3's PPO ``learn`` on each (its rollouts and updates), env
  steps per second, with 8 and with 64 worlds;
- ``learning``: SB3's PPO and DQN on paper-n3, ``--steps`` env steps each
  (defaults but ReLU, which the runtime flies, and the trainer's discount
  0.95; DQN with two gradient steps per vector step, as the trainer's
  ``train_every = 4`` with 8 worlds), once on the adapter's default reward
  scaling (the trainer's: x 1e-3, clipped to 0.1) and once on the raw
  reward; each network is exported with ``tfdqn.export_torch`` (its gate
  verdict recorded, the blob written even below the bar) and flown by
  ``tfdqn.evaluate`` on ``--episodes`` held-out episodes from ``--seed``.

Training seeds are 0; nothing was tuned on the evaluation seed. The
figures depend on the machine and on what else runs on it.
"""

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

# Measure the installed package, not this folder's sources (see bench.py).
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    del sys.path[0]

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import stable_baselines3  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import DQN, PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402

import tfdqn  # noqa: E402

SCENARIO = "paper-n3"
N_ENVS = 8


def adapter(reward_scale=1e-3, reward_clip=0.1, n_envs=N_ENVS):
    return tfdqn.sb3_vec_env(SCENARIO, n_envs, reward_scale=reward_scale, reward_clip=reward_clip)


def dummy(n_envs=N_ENVS):
    return DummyVecEnv([lambda: gymnasium.make(tfdqn.env_id(SCENARIO)) for _ in range(n_envs)])


def rollout_steps_per_s(env, vector_steps: int) -> float:
    env.seed(0)
    env.reset()
    actions = np.random.default_rng(0).integers(0, env.action_space.n, size=(vector_steps, env.num_envs))
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return vector_steps * env.num_envs / (time.perf_counter() - start)


def ppo(env, seed=0, **kwargs):
    return PPO("MlpPolicy", env, seed=seed, gamma=0.95, device="cpu", verbose=0,
               policy_kwargs=dict(net_arch=[64, 64], activation_fn=torch.nn.ReLU), **kwargs)


def dqn(env, seed=0):
    return DQN("MlpPolicy", env, seed=seed, gamma=0.95, device="cpu", verbose=0, learning_starts=5_000,
               buffer_size=100_000, target_update_interval=500, exploration_fraction=0.2, train_freq=1,
               gradient_steps=2, policy_kwargs=dict(net_arch=[64, 64]))


def network(model) -> torch.nn.Module:
    if isinstance(model, DQN):
        return model.q_net
    policy = model.policy
    return torch.nn.Sequential(*policy.mlp_extractor.policy_net, policy.action_net)


def learn_steps_per_s(make_env, n_envs: int) -> float:
    """PPO's env steps per second over two rollouts of 16,384 steps each,
    whatever the number of worlds (the same updates per rollout)."""
    model = ppo(VecMonitor(make_env(n_envs=n_envs)), n_steps=16_384 // n_envs)
    steps = 2 * 16_384
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def learning(algo: str, scaled: bool, steps: int, episodes: int, seed: int, tmp: Path) -> dict:
    env = VecMonitor(adapter() if scaled else adapter(reward_scale=1.0, reward_clip=0.0))
    model = (ppo if algo == "ppo" else dqn)(env)
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start
    out = tmp / f"{algo}-{'scaled' if scaled else 'raw'}.tfdqn"
    report = tfdqn.export_torch(network(model), SCENARIO, out, steps=steps, recipe=f"bench_sb3 {algo}",
                                allow_low_agreement=True)
    figures = tfdqn.evaluate(tfdqn.Policy(out), SCENARIO, episodes=episodes, seed=seed)
    return {
        "run": f"{algo}-{'scaled' if scaled else 'raw'}",
        "algo": algo,
        "reward": "trainer scaling (x 1e-3, clip 0.1)" if scaled else "raw Algorithm 1",
        "steps": steps,
        "train_seconds": seconds,
        "gate_agreement": report["report"]["agreement"],
        "gate_passed": report["report"]["passed"],
        "avg_visible_steps": figures["avg_visible_steps"],
        "visible_ci95": figures["ci95"]["avg_visible_steps"],
        "collision_episodes": figures["collision_episodes"],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=100_000, help="env steps of each learning run")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    p.add_argument("--seed", type=int, default=2026, help="evaluation seed (held out)")
    p.add_argument("--core", type=int, default=None, help="the core to pin to (default: the last allowed)")
    p.add_argument("--json", type=Path, help="write the figures here")
    a = p.parse_args()
    core = a.core if a.core is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    torch.set_num_threads(1)

    throughput = {
        "adapter_steps_per_s": rollout_steps_per_s(adapter(), 5_000),
        "dummy_vec_env_steps_per_s": rollout_steps_per_s(dummy(), 1_000),
    }
    # PPO's own work per vector step (a policy forward pass) is shared by
    # the worlds: with more of them the env's cost is what is left.
    for n in (N_ENVS, 64):
        throughput[f"ppo_learn_{n}_adapter_steps_per_s"] = learn_steps_per_s(adapter, n)
        throughput[f"ppo_learn_{n}_dummy_vec_env_steps_per_s"] = learn_steps_per_s(dummy, n)
        throughput[f"ppo_learn_{n}_ratio"] = (throughput[f"ppo_learn_{n}_adapter_steps_per_s"]
                                             / throughput[f"ppo_learn_{n}_dummy_vec_env_steps_per_s"])
    throughput["rollout_ratio"] = throughput["adapter_steps_per_s"] / throughput["dummy_vec_env_steps_per_s"]
    for k, v in throughput.items():
        print(f"{k:<40} {v:12.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        runs = []
        for algo in ("ppo", "dqn"):
            for scaled in (True, False):
                r = learning(algo, scaled, a.steps, a.episodes, a.seed, Path(tmp))
                print(f"{algo} {r['reward']:<36} {r['avg_visible_steps']:6.1f} visible (gate {100 * r['gate_agreement']:.1f} %) "
                      f"in {r['train_seconds']:.0f} s")
                runs.append(r)
    result = {
        "scenario": SCENARIO,
        "n_envs": N_ENVS,
        "eval_seed": a.seed,
        "eval_episodes": a.episodes,
        "throughput": throughput,
        "learning": runs,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "core": core,
    }
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
