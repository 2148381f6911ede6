"""A small DQN in numpy alone on the native vector env, then the greedy
network against random moves on the same evaluation episodes.

    python python/examples/train_dqn.py [--steps 200000] [--scenario paper-n3]

One visible loop (act, store, learn, log), CleanRL style; no deep-learning
library. The repository's own trainer (`tfdqn train`) is the real one: this
is the shape of a Gymnasium training loop on `tfdqn`, Gymnasium 1.x's
next-step autoreset included (a step that follows an episode's end is the
next episode's first observation, not a transition, so it is not stored).
"""

import argparse

import gymnasium
import numpy as np

import tfdqn  # noqa: F401  (registers tfdqn/<scenario>-v0)


class QNet:
    """An MLP obs -> Q-values, its gradients by hand, Adam."""

    def __init__(self, sizes, rng, lr):
        self.params = []
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            self.params += [rng.normal(0, np.sqrt(2 / fan_in), (fan_in, fan_out)).astype(np.float32),
                            np.zeros(fan_out, np.float32)]
        self.m = [np.zeros_like(p) for p in self.params]
        self.v = [np.zeros_like(p) for p in self.params]
        self.lr, self.t = lr, 0

    def forward(self, x, keep=False):
        acts = [x]
        for k in range(0, len(self.params), 2):
            x = x @ self.params[k] + self.params[k + 1]
            if k + 2 < len(self.params):
                x = np.maximum(x, 0)
            acts.append(x)
        return (x, acts) if keep else x

    def learn(self, x, actions, targets):
        """One Adam step on the Huber loss of Q(x, actions) against targets."""
        q, acts = self.forward(x, keep=True)
        err = q[np.arange(len(x)), actions] - targets
        grad = np.zeros_like(q)
        grad[np.arange(len(x)), actions] = np.clip(err, -1, 1) / len(x)
        grads = []
        for k in range(len(self.params) - 2, -1, -2):
            grads = [acts[k // 2].T @ grad, grad.sum(0)] + grads
            grad = (grad @ self.params[k].T) * (acts[k // 2] > 0)
        self.t += 1
        for p, g, m, v in zip(self.params, grads, self.m, self.v):
            m[:] = 0.9 * m + 0.1 * g
            v[:] = 0.999 * v + 0.001 * g * g
            p -= self.lr * (m / (1 - 0.9**self.t)) / (np.sqrt(v / (1 - 0.999**self.t)) + 1e-8)
        return float(np.mean(err**2))

    def copy_from(self, other):
        self.params = [p.copy() for p in other.params]


def evaluate(scenario, act, episodes, seed=1_000_000):
    """Mean visible steps over `episodes` episodes seeded seed, seed+1, ..."""
    envs = gymnasium.make_vec(tfdqn.env_id(scenario), num_envs=episodes, vectorization_mode="vector_entry_point")
    obs, _ = envs.reset(seed=seed)
    visible, running = np.zeros(episodes), np.ones(episodes, bool)
    while running.any():
        obs, _, term, trunc, info = envs.step(act(obs))
        visible += info["visible"] & running
        running &= ~(term | trunc)
    return visible.mean()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper-n3")
    p.add_argument("--steps", type=int, default=200_000, help="world steps in all")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()

    rng = np.random.default_rng(a.seed)
    envs = gymnasium.make_vec(tfdqn.env_id(a.scenario), num_envs=a.num_envs, vectorization_mode="vector_entry_point")
    n_actions = int(envs.single_action_space.n)
    q = QNet([tfdqn.OBS_LEN, 64, 64, n_actions], rng, lr=5e-4)
    target = QNet([tfdqn.OBS_LEN, 64, 64, n_actions], rng, lr=0)
    target.copy_from(q)
    gamma, batch, reward_scale = 0.95, 64, 1e-3
    cap = 100_000
    buf_obs = np.zeros((cap, tfdqn.OBS_LEN), np.float32)
    buf_next = np.zeros_like(buf_obs)
    buf_act, buf_rew, buf_done = np.zeros(cap, np.int64), np.zeros(cap, np.float32), np.zeros(cap, bool)
    size = head = 0

    obs, _ = envs.reset(seed=a.seed)
    after_end = np.zeros(a.num_envs, bool)  # the next step is an autoreset
    ep_visible, finished, loss = np.zeros(a.num_envs), [], 0.0
    rounds = max(1, a.steps // a.num_envs)
    log_every = max(1, rounds // 10)
    for t in range(rounds):
        # Act: epsilon-greedy, epsilon from 1 to 0.05 over the first half.
        eps = max(0.05, 1 - t / (0.5 * rounds))
        actions = np.argmax(q.forward(obs), axis=1)
        explore = rng.random(a.num_envs) < eps
        actions[explore] = rng.integers(0, n_actions, explore.sum())
        next_obs, reward, term, trunc, info = envs.step(actions)

        # Store: every world's transition, except the autoreset steps.
        for i in np.flatnonzero(~after_end):
            buf_obs[head], buf_next[head], buf_act[head] = obs[i], next_obs[i], actions[i]
            buf_rew[head], buf_done[head] = np.clip(reward[i] * reward_scale, -1, 1), term[i]
            head, size = (head + 1) % cap, min(size + 1, cap)
        ep_visible += info["visible"]
        ended = term | trunc
        finished += list(ep_visible[ended])
        ep_visible[ended] = 0
        after_end, obs = ended, next_obs

        # Learn: double-DQN targets, one minibatch per vector step.
        if size >= 1_000:
            idx = rng.integers(0, size, batch)
            best = np.argmax(q.forward(buf_next[idx]), axis=1)
            next_q = target.forward(buf_next[idx])[np.arange(batch), best]
            loss = q.learn(buf_obs[idx], buf_act[idx], buf_rew[idx] + gamma * next_q * ~buf_done[idx])
        if t % 500 == 0:
            target.copy_from(q)

        # Log.
        if (t + 1) % log_every == 0:
            recent = finished[-20:]
            print(f"step {(t + 1) * a.num_envs:>8}  epsilon {eps:.2f}  loss/td {loss:.4f}  "
                  f"episode/visible_steps {np.mean(recent) if recent else float('nan'):6.1f} ({len(finished)} episodes)")

    trained = evaluate(a.scenario, lambda o: np.argmax(q.forward(o), axis=1), 16)
    random = evaluate(a.scenario, lambda o: rng.integers(0, n_actions, len(o)), 16)
    print(f"evaluation, 16 episodes: DQN {trained:.1f} visible steps of 500, random moves {random:.1f}")


if __name__ == "__main__":
    main()
