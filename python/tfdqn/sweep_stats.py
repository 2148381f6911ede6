"""A sweep's statistics: the field's aggregate figures for RL results
(Agarwal et al. 2021, "Deep Reinforcement Learning at the Edge of the
Statistical Precipice"), computed by scipy.

For each recipe and held-out scenario the data are the per-episode visible
steps of every training seed's blob on the same held-out episodes (one
array per seed). The figures:

- ``mean`` and ``iqm`` (the interquartile mean: the mean of the middle 50 %,
  ``scipy.stats.trim_mean(x, 0.25)``, rliable's ``aggregate_iqm``) over all
  seeds' episodes, each with ``ci95``, a stratified bootstrap interval,
  strata the training seeds: each seed's episodes resampled within that
  seed. It holds the seeds fixed: it measures how precisely these seeds'
  blobs are measured on the held-out episodes, not how much a new seed
  would differ (the per-seed means, ``seed_means`` in the report, show
  that; with few seeds no resampling of seeds can). Resampling the seeds
  within each episode instead (rliable's runs within a task, with episodes
  as tasks) was tried and dropped: it treats a seed's episodes as
  independent draws of seeds, and gave intervals narrower than the spread
  of two seeds' means;
- ``probability_of_improvement`` of each recipe over each other:
  P(X > Y) with X and Y a seed's mean score of each recipe, ties counting
  one half, averaged over the held-out scenarios (Agarwal et al.'s
  definition, tasks = scenarios), from scipy's Mann-Whitney U;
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
    result = stats.bootstrap(
        tuple(strata),
        statistic,
        paired=False,
        vectorized=True,
        axis=-1,
        confidence_level=CONFIDENCE,
        n_resamples=N_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(BOOTSTRAP_SEED),
    )
    return [float(result.confidence_interval.low), float(result.confidence_interval.high)]


def aggregate(per_seed: list[np.ndarray]) -> dict:
    """``mean`` and ``iqm`` of one recipe on one scenario, from one array of
    per-episode scores per training seed (all over the same episodes)."""
    by_seed = list(per_seed)
    return {
        name: {"value": float(statistic(*by_seed)), "ci95": stratified_interval(by_seed, statistic)}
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
