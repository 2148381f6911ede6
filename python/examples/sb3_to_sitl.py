"""Stable-Baselines3 on the native vector env, exported to a blob, flown in SITL.

    python python/examples/sb3_to_sitl.py [--algo ppo|dqn] [--steps 100000]
        [--scenario paper-n3] [--out runs/sb3/policy.tfdqn] [--tfdqn target/release/tfdqn]

1. SB3 learns on ``tfdqn.sb3_vec_env`` (every world stepped in one Rust
   call, SB3's same-step autoreset, the trainer's reward scaling).
2. ``tfdqn.export_torch`` writes the network as a ``.tfdqn`` blob through
   ``tfdqn export``'s quantiser and agreement gate. PPO's actor needs ReLU
   (the runtime's activation), so it trains with ``activation_fn=nn.ReLU``;
   its logits' argmax is the move, as a Q-network's is.
3. ``tfdqn.evaluate`` flies the blob as ``tfdqn eval`` does (int8, shield,
   sweep), and ``tfdqn sitl run`` flies it again over MAVLink UDP in
   lockstep, where the figures are ``eval``'s bit for bit.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import torch
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.vec_env import VecMonitor

import tfdqn

ROOT = Path(__file__).resolve().parents[2]


def train(algo: str, scenario: str, steps: int, seed: int) -> torch.nn.Module:
    """The network SB3 learns in ``steps`` environment steps, as a module
    ``export_torch`` takes."""
    env = VecMonitor(tfdqn.sb3_vec_env(scenario, 8))
    common = dict(seed=seed, gamma=0.95, verbose=0, device="cpu")
    if algo == "dqn":
        # Two gradient steps per vector step (16 transitions), as the
        # trainer's `train_every = 4` with 8 worlds.
        model = DQN("MlpPolicy", env, learning_starts=5_000, buffer_size=100_000, target_update_interval=500,
                    exploration_fraction=0.2, train_freq=1, gradient_steps=2,
                    policy_kwargs=dict(net_arch=[64, 64]), **common)
        model.learn(steps)
        return model.q_net
    model = PPO("MlpPolicy", env, policy_kwargs=dict(net_arch=[64, 64], activation_fn=torch.nn.ReLU), **common)
    model.learn(steps)
    policy = model.policy
    return torch.nn.Sequential(*policy.mlp_extractor.policy_net, policy.action_net)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=["ppo", "dqn"], default="ppo")
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--scenario", default="paper-n3")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=10, help="evaluation episodes (eval and SITL)")
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "sb3" / "policy.tfdqn")
    p.add_argument("--tfdqn", type=Path, default=ROOT / "target" / "release" / "tfdqn")
    p.add_argument("--allow-low-agreement", action="store_true")
    a = p.parse_args()
    torch.manual_seed(a.seed)
    torch.set_num_threads(1)

    net = train(a.algo, a.scenario, a.steps, a.seed)
    report = tfdqn.export_torch(net, a.scenario, a.out, steps=a.steps, recipe=f"sb3 {a.algo} example",
                                allow_low_agreement=a.allow_low_agreement)
    print(f"exported {a.out}: int8 agreement {100 * report['report']['agreement']:.2f} %")

    figures = tfdqn.evaluate(tfdqn.Policy(a.out), a.scenario, episodes=a.episodes, seed=a.seed)
    print(f"eval: {figures['avg_visible_steps']:.1f} visible steps of {figures['t_max']} "
          f"({figures['collision_episodes']} collision episodes)")

    with tempfile.TemporaryDirectory() as tmp:
        sitl_json = Path(tmp) / "sitl.json"
        subprocess.run([a.tfdqn, "sitl", "run", "--scenario", a.scenario, "--policy", a.out,
                        "--episodes", str(a.episodes), "--seed", str(a.seed), "--json", sitl_json],
                       check=True)
        sitl = json.loads(sitl_json.read_text())
    visible = sitl["avg_visible_steps"]
    print(f"sitl (MAVLink over UDP, lockstep): {visible:.1f} visible steps")
    if visible != figures["avg_visible_steps"]:
        sys.exit(f"SITL flew {visible} visible steps but eval {figures['avg_visible_steps']}: lockstep must equal eval")


if __name__ == "__main__":
    main()
