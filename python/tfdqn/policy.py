"""Policy blobs in Python: fly a ``.tfdqn`` blob, and evaluate it as
``tfdqn eval`` does."""

import json
from typing import Any

import numpy as np

from tfdqn import _core
from tfdqn._spaces import seed_u64

SEARCHES = ("grid", "belief", "off")


class Policy:
    """A validated ``.tfdqn`` blob, flown through the runtime (the int8
    network, the shield, the lost-target sweep: the code on the flight
    controller).

    - ``act(obs, action_mask)``: the network's best move for one
      observation among the allowed ones (``info["action_mask"]`` of a
      tfdqn environment is the shield's), ties to the lowest index. A pure
      function, for learners and batch scoring.
    - ``decide(env)``: the whole decide path at the environment's current
      tick, as ``tfdqn eval``, SITL and the firmware fly the blob: it adds
      the lost-target sweep and, for a contract v2 blob, its own motion and
      the road-map belief, and so keeps memory between ticks. It follows
      one episode at a time (a reset starts it afresh); step the
      environment with the move it returns.

    ``shield`` and ``search`` (``"grid"``, the runtime's sweep and the
    firmware's default; ``"belief"``, the sweep to the road-map belief;
    ``"off"``) set how ``decide`` and :func:`evaluate` fly it. A blob that
    fails to load raises ``ValueError`` naming the file and the cause.
    """

    def __init__(self, path, *, shield: bool = True, search: str = "grid"):
        if search not in SEARCHES:
            raise ValueError(f"search {search!r} is not one of {SEARCHES}")
        self._core = _core.Policy(str(path), shield=bool(shield), search=search)

    path = property(lambda self: self._core.path, doc="The file it was loaded from.")
    name = property(lambda self: self._core.name, doc="Its name in tables: the file name.")
    contract = property(lambda self: self._core.contract, doc='Its observation contract, "v1" or "v2".')
    obs_len = property(lambda self: self._core.obs_len, doc="Features its network reads.")
    n_actions = property(lambda self: self._core.n_actions, doc="Moves its network scores.")
    shield = property(lambda self: self._core.shield, doc="Whether decide() flies with the shield.")
    search = property(lambda self: self._core.search, doc="How decide() searches for a lost target.")

    @property
    def metadata(self) -> dict[str, Any]:
        """What the blob records of itself: ``scenario``, ``training_steps``,
        ``tool_version`` (the writer), ``gate`` (the export's agreement
        check) and ``envelope`` (the vehicles and worlds it was trained for)."""
        return json.loads(self._core.metadata_json)

    def q_values(self, obs) -> np.ndarray:
        """The int8 network's Q-values of ``obs``, dequantised (float32, one per move)."""
        return self._core.q_values(_observation(obs))

    def act(self, obs, action_mask=None) -> int:
        """The network's best move for ``obs`` among ``action_mask`` (one bool
        per move; every move when ``None``), ties to the lowest index."""
        mask = None if action_mask is None else np.ascontiguousarray(action_mask, dtype=np.bool_).reshape(-1)
        return self._core.act(_observation(obs), mask)

    def decide(self, env) -> int:
        """The move the runtime's decide path flies at ``env``'s current tick
        (``env``: a tfdqn environment, wrapped or not)."""
        core = getattr(getattr(env, "unwrapped", env), "_core", None)
        if not isinstance(core, _core.Env):
            raise TypeError(f"decide() flies a tfdqn environment (tfdqn.make, gym.make), not {type(env).__name__}")
        return self._core.decide(core)

    def shield_counters(self) -> dict[str, int]:
        """The shield's interventions in the episode ``decide`` follows, by cause."""
        return self._core.shield_counters()

    def __repr__(self) -> str:
        return f"Policy({self.path!r}, contract={self.contract!r}, shield={self.shield}, search={self.search!r})"


def _observation(obs) -> np.ndarray:
    return np.ascontiguousarray(obs, dtype=np.float32).reshape(-1)


def evaluate(
    policy,
    scenario: str,
    episodes: int = 100,
    seed: int = 0,
    *,
    dynamics: str | None = None,
    force: bool = False,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Flies ``policy`` on ``episodes`` episodes of ``scenario`` from ``seed``
    and returns what ``tfdqn eval --json`` writes, key for key and figure
    for figure (the same Rust function computes both).

    ``policy``: a :class:`Policy` (flown with its ``search``; the CLI always
    flies the shield, so a policy with ``shield=False`` is refused), a
    ``.tfdqn`` path, or a baseline's name (``random``, ``greedy``,
    ``lookahead``, ``belief``, ``oracle``). ``scenario``: a shipped name or a
    TOML path. ``dynamics``: ``discrete``, ``multicopter`` or ``windy``
    (``--dynamics``; the scenario's own when ``None``). ``force``: fly a blob
    outside its training envelope. ``jobs``: threads (every core when
    ``None``); the figures do not depend on it.
    """
    if isinstance(policy, Policy):
        if not policy.shield:
            raise ValueError(
                "evaluate() flies the shield, as `tfdqn eval` does: load the policy with shield=True "
                "(fly decide() in your own loop to measure it without)"
            )
        arg, search = policy.path, policy.search
    elif isinstance(policy, (str,)) or hasattr(policy, "__fspath__"):
        arg, search = str(policy), "grid"
    else:
        raise TypeError(f"policy must be a tfdqn.Policy, a .tfdqn path or a baseline's name, not {type(policy).__name__}")
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    seed = seed_u64(seed)
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer))):
        raise ValueError(f"jobs must be a positive integer or None, got {jobs!r}")
    text = _core.evaluate(
        arg, str(scenario), int(episodes), int(seed), search, dynamics, bool(force), None if jobs is None else int(jobs)
    )
    return json.loads(text)
