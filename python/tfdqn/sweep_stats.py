"""A sweep's statistics: the field's aggregate figures for RL results
(Agarwal et al. 2021, "Deep Reinforcement Learning at the Edge of the
Statistical Precipice"), computed by scipy.

For each recipe and held-out scenario the data are the per-episode visible
steps of every training seed's blob on the same held-out episodes (one
array per seed). The figures:

- ``mean`` and ``iqm`` (the interquartile mean: the mean of the middle 50 %,
  ``scipy.stats.trim_mean(x, 0.25)``, rliable's ``aggregate_iqm``) over all
  seeds' episodes, each with two 95 % percentile bootstrap intervals:
  ``ci95``, stratified, strata the training seeds: each seed's episodes
  resampled within that seed. It holds the seeds fixed: it measures how
  precisely these seeds' blobs are measured on the held-out episodes, not
  how much a new seed would differ. ``ci95_seeds`` resamples the seeds
  whole (a cluster bootstrap: each resample draws seeds with replacement
  and pools their episodes): how much the figure moves with the training
  seeds, which is what a claim about a recipe needs; none below three
  seeds, where no resampling of seeds can say. ``ci95_seeds_and_episodes``
  resamples both at once (seeds and episodes drawn independently, every
  seed having flown the same episodes): how the figure would move with
  other seeds on other episodes, the widest of the three. Resampling the seeds
  within each episode instead (rliable's runs within a task, with episodes
  as tasks) was tried and dropped: it treats a seed's episodes as
  independent draws of seeds, and gave intervals narrower than the spread
  of two seeds' means;
- across scenarios (``normalized_aggregate``), rliable's aggregate: the
  mean and IQM of every seed's mean score divided by the scenario's
  normaliser (the oracle's, in ``bench_stats``), with a stratified
  bootstrap over the seeds within each scenario (Agarwal et al.'s runs
  within tasks);
- ``probability_of_improvement`` of each recipe over each other:
  P(X > Y) with X and Y a seed's mean score of each recipe, ties counting
  one half, averaged over the held-out scenarios (Agarwal et al.'s
  definition, tasks = scenarios), from scipy's Mann-Whitney U;
- ``difference``: one recipe's mean less another's on one task, from the
  seeds' means, with an interval over the seeds of both (each resampled
  on its own): a claim that one recipe beats another there needs the
  interval above zero;
- a performance profile: per recipe, the fraction of episodes (all seeds)
  with more than tau visible steps, for every tau.

rliable itself is not used: rliable 1.2.0 imports ``arch`` (7.2.0), which
failed to import beside the pandas pip installed with it (3.1.2:
``deprecate_kwarg() missing ... 'new_arg_name'``); the same figures from
scipy need no pinning of a third-party stack.
"""

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
N_RESAMPLES = 2000
# The bootstrap's seed: the report is the same on every run of the same trials.
BOOTSTRAP_SEED = 0


def iqm(*samples, axis=-1):
    """The interquartile mean of all samples together (rliable's ``aggregate_iqm``)."""
    return stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def mean(*samples, axis=-1):
    """The mean of all samples together."""
    return np.mean(np.concatenate(samples, axis=axis), axis=axis)


def _percentile_interval(samples: tuple, statistic, **options) -> list[float]:
    """scipy's percentile bootstrap interval of ``statistic`` over
    ``samples`` at this module's confidence, resamples and seed (so every
    report is the same on every run); ``options`` are the call's own
    (``paired``, ``vectorized``, ``axis``)."""
    result = stats.bootstrap(
        samples,
        statistic,
        confidence_level=CONFIDENCE,
        n_resamples=N_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(BOOTSTRAP_SEED),
        **options,
    )
    return [float(result.confidence_interval.low), float(result.confidence_interval.high)]


def stratified_interval(strata: list[np.ndarray], statistic) -> list[float] | None:
    """A percentile bootstrap interval of ``statistic`` over the strata's
    values pooled, resampling within each stratum.

    scipy's ``bootstrap`` given several samples with ``paired=False``
    resamples each sample independently, with replacement, at its own
    size: that is the stratified bootstrap. Every resample keeps each
    stratum's count, so each stratum weighs in every resample what it
    weighs in the data. Percentile intervals, as rliable's, because BCa's
    jackknife breaks down on a stratum whose values are all equal. None
    when some stratum has fewer than two values (nothing to resample).
    """
    if not strata or any(len(s) < 2 for s in strata):
        return None
    if all(np.all(s == strata[0].flat[0]) for s in strata):
        value = float(strata[0].flat[0])
        return [value, value]
    return _percentile_interval(tuple(strata), statistic, paired=False, vectorized=True, axis=-1)


# Fewest seeds a seed-resampling interval is given for: with two, a
# resample is one of three pools, and the interval is their spread.
MIN_SEEDS_TO_RESAMPLE = 3


def seed_interval(per_seed: list[np.ndarray], statistic) -> list[float] | None:
    """A percentile bootstrap interval of ``statistic`` over the episodes of
    seeds resampled whole (a cluster bootstrap): scipy's ``bootstrap``
    resamples the seeds' indices, and each resample's statistic pools the
    episodes of the seeds it drew. None below ``MIN_SEEDS_TO_RESAMPLE``."""
    if len(per_seed) < MIN_SEEDS_TO_RESAMPLE:
        return None
    if all(np.all(s == per_seed[0].flat[0]) for s in per_seed):
        value = float(per_seed[0].flat[0])
        return [value, value]

    def pooled(indices):
        return statistic(*(per_seed[int(i)] for i in indices))

    return _percentile_interval((np.arange(len(per_seed)),), pooled, vectorized=False)


def crossed_interval(per_seed: list[np.ndarray], statistic) -> list[float] | None:
    """A percentile bootstrap interval of ``statistic`` with the seeds and
    the episodes both resampled (every seed flew the same episodes): scipy's
    ``bootstrap`` draws seed indices and episode indices independently, and
    each resample's statistic pools the drawn seeds' scores on the drawn
    episodes. How the figure would move with other seeds and other
    episodes. None below ``MIN_SEEDS_TO_RESAMPLE`` seeds, or when the seeds
    flew different numbers of episodes."""
    if len(per_seed) < MIN_SEEDS_TO_RESAMPLE or len({len(s) for s in per_seed}) != 1 or len(per_seed[0]) < 2:
        return None
    scores = np.stack(per_seed)
    if np.all(scores == scores.flat[0]):
        return [float(scores.flat[0])] * 2

    def pooled(seeds, episodes):
        return statistic(scores[np.ix_(seeds.astype(int), episodes.astype(int))].ravel())

    return _percentile_interval((np.arange(scores.shape[0]), np.arange(scores.shape[1])), pooled,
                                paired=False, vectorized=False)


def aggregate(per_seed: list[np.ndarray]) -> dict:
    """``mean`` and ``iqm`` of one recipe on one scenario, from one array of
    per-episode scores per training seed (all over the same episodes)."""
    by_seed = list(per_seed)
    return {
        name: {
            "value": float(statistic(*by_seed)),
            "ci95": stratified_interval(by_seed, statistic),
            "ci95_seeds": seed_interval(by_seed, statistic),
            "ci95_seeds_and_episodes": crossed_interval(by_seed, statistic),
        }
        for name, statistic in (("mean", mean), ("iqm", iqm))
    }


def normalized_aggregate(seed_means_by_task: list[np.ndarray], normalizers: list[float]) -> dict:
    """rliable's aggregate over tasks: ``mean`` and ``iqm`` of every seed's
    mean score on every task, each divided by that task's normaliser, with
    a 95 % stratified bootstrap interval (scipy's ``bootstrap`` given one
    sample per task, ``paired=False``: the seeds resampled within each
    task, Agarwal et al.'s stratified bootstrap). None for an interval when
    a task has fewer than two seeds."""
    scaled = [np.asarray(m, dtype=float) / n for m, n in zip(seed_means_by_task, normalizers, strict=True)]
    return {
        name: {"value": float(statistic(*scaled)), "ci95": stratified_interval(scaled, statistic)}
        for name, statistic in (("mean", mean), ("iqm", iqm))
    }


def probability_of_improvement(x_by_task: list[np.ndarray], y_by_task: list[np.ndarray]) -> float:
    """P(X > Y) averaged over tasks, X and Y the runs' scores of two recipes
    on one task: the Mann-Whitney U of X over Y divided by the pairs
    (ties count one half), as Agarwal et al. define it."""
    values = [
        stats.mannwhitneyu(x, y).statistic / (len(x) * len(y)) for x, y in zip(x_by_task, y_by_task, strict=True)
    ]
    return float(np.mean(values))


def difference(x_seed_means: np.ndarray, y_seed_means: np.ndarray) -> dict:
    """The difference of two recipes' means on one task, X's less Y's, from
    each seed's mean score, with a percentile bootstrap interval over the
    seeds (scipy's ``bootstrap`` given the two recipes' seeds,
    ``paired=False``: each recipe's seeds resampled on their own, since
    the seeds of two recipes are independent training runs). When both flew
    the same episodes their noise is common to the two and cancels; what is
    left is the seeds'. None for the interval below
    ``MIN_SEEDS_TO_RESAMPLE`` seeds on either side."""
    x, y = (np.asarray(m, dtype=float) for m in (x_seed_means, y_seed_means))
    value = float(x.mean() - y.mean())
    if min(len(x), len(y)) < MIN_SEEDS_TO_RESAMPLE:
        return {"value": value, "ci95_seeds": None}
    if np.all(x == x[0]) and np.all(y == y[0]):
        return {"value": value, "ci95_seeds": [value, value]}
    def gap(a, b, axis=-1):
        return np.mean(a, axis=axis) - np.mean(b, axis=axis)

    return {"value": value, "ci95_seeds": _percentile_interval((x, y), gap, paired=False, vectorized=True)}


def profile(per_seed: list[np.ndarray], t_max: int) -> tuple[np.ndarray, np.ndarray]:
    """The performance profile: for tau = 0..t_max, the fraction of all
    episodes with more than tau visible steps (rliable's score distribution)."""
    scores = np.concatenate(per_seed)
    taus = np.arange(t_max + 1)
    return taus, (scores[:, None] > taus[None, :]).mean(axis=0)


def plot_profiles(curves: dict, path) -> None:
    """One panel per held-out scenario, one line per recipe; ``curves`` is
    ``{scenario: {recipe: (taus, fractions)}}``. A PNG, by matplotlib's Agg
    backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 3.6), squeeze=False)
    for ax, (scenario, recipes) in zip(axes[0], curves.items(), strict=True):
        for recipe, (taus, fractions) in recipes.items():
            ax.step(taus, fractions, where="post", label=recipe)
        ax.set_title(f"held out: {scenario}")
        ax.set_xlabel("visible steps tau")
        ax.set_ylabel("fraction of episodes > tau")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
