"""The suite's aggregate statistics over tasks, by rliable (Agarwal et al. 2021, *Deep
Reinforcement Learning at the Edge of the Statistical Precipice*): performance profiles, the
optimality gap and the probability of improvement of every pair of policies, each with its
stratified bootstrap 95 % interval (episodes resampled within each task).

**The per-episode score** is the fraction of the episode ridden: the time until the rider falls
(``track``: or first leaves the reference, ``metrics.tracking_lost``) over the time limit, so 1
is a success as the suite counts it. rliable's statistics need a score per run and task; a
success alone (0 or 1) would make every profile flat between 0 and 1, while the time ridden
tells a rider that falls at once from one that falls at the last push. rliable's runs are
here episodes: the same test episodes for every policy.

- **Performance profile**: the fraction of the (episode, task) scores at or above τ, for τ in
  ``TAUS`` (rliable's score distribution counts scores above τ; at or above makes its last
  point, τ = 1, the success rate over tasks).
- **Optimality gap**: 1 − the mean of the scores (the mean fraction of the time limit not
  ridden).
- **Probability of improvement** P(X > Y): per task the probability that X rides a random
  episode longer than Y rides a random episode (Mann–Whitney; ties count half), averaged over
  the tasks both can ride.

A policy that cannot ride a task (n/a) has no scores there: its profile and gap are over its
own tasks (listed beside them), a pair's probability over the tasks both ride. The metrics
are rliable's (``rliable.metrics``; the probability of improvement vectorized over resamples,
``probability_of_improvement``, equal to rliable's), the stratified bootstrap ``statistics``'
own (its doc says why), paired: each resample draws the same episodes for every policy.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np

from unirider.evaluation.stats import BOOTSTRAP_SEED, percentile_interval

#: The thresholds of the performance profiles (fraction of the time limit ridden).
TAUS = tuple(np.round(np.linspace(0.0, 1.0, 21), 2).tolist())
#: Bootstrap resamples of the aggregate statistics.
REPS = 2000


def require_rliable() -> Any:
    """rliable's metrics (``rliable.metrics``: numpy and scipy only)."""
    try:
        from rliable import metrics
    except ImportError as e:
        raise ImportError("the suite's aggregate statistics need rliable: pip install 'unirider[stats]'") from e
    return metrics


def resampled(n: int, reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, n) episode indices drawn with replacement: one stratum (a task's episodes)."""
    return rng.integers(0, n, size=(reps, n))


def statistics(
    scores: dict[str, dict[str, np.ndarray]], reps: int = REPS, seed: int = BOOTSTRAP_SEED
) -> dict[str, Any]:
    """rliable's statistics (module doc) of ``scores``: policy → task → (episodes,) scores in
    [0, 1], the tasks a policy cannot ride absent. Deterministic for a ``seed``.

    The stratified bootstrap is this module's, not ``rliable.library``'s (which needs ``arch``
    < 8, and that does not import under pandas 3): each resample draws every task's episodes
    with replacement, the same draw for every policy (they rode the same episodes), and the
    interval is the resamples' 2.5–97.5 percentiles, as rliable's ``percentile`` method."""
    metrics = require_rliable()
    tasks = list(dict.fromkeys(t for by_task in scores.values() for t in by_task))
    rng = np.random.default_rng(seed)
    draws = {t: resampled(len(next(s[t] for s in scores.values() if t in s)), reps, rng) for t in tasks}
    taus = np.array(TAUS)
    profiles: dict[str, Any] = {}
    gaps: dict[str, Any] = {}
    for policy, by_task in scores.items():
        own = list(by_task)
        matrix = np.column_stack([by_task[t] for t in own])  # (episodes, tasks)
        boot = np.stack([by_task[t][draws[t]] for t in own], axis=-1)  # (reps, episodes, tasks)
        profile = (matrix[None, :, :] >= taus[:, None, None]).mean(axis=(1, 2))
        boot_profile = (boot[:, None, :, :] >= taus[None, :, None, None]).mean(axis=(2, 3))
        profiles[policy] = {
            "tasks": own,
            "profile": profile.tolist(),
            "ci95": percentile_interval(boot_profile).tolist(),
        }
        # rliable's optimality gap (γ = 1) of each resample, vectorized: 1 − mean(min(x, 1)).
        boot_gap = 1.0 - np.minimum(boot, 1.0).mean(axis=(1, 2))
        value = float(metrics.aggregate_optimality_gap(matrix))
        gaps[policy] = {"tasks": own, "value": value, "ci95": percentile_interval(boot_gap).tolist()}
    return {
        "performance_profile": {"tau": list(TAUS), "policies": profiles},
        "optimality_gap": gaps,
        "probability_of_improvement": improvements(scores, draws),
    }


def probability_of_improvement(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P(X > Y) of one task, ties counted half, for each row of ``a`` and ``b`` (…, episodes):
    Mann–Whitney's U over n_a·n_b from the midranks of the pooled sample, rliable's
    ``probability_of_improvement`` of the task vectorized over resamples."""
    import scipy.stats  # with rliable (the extra stats)

    n_a, n_b = a.shape[-1], b.shape[-1]
    ranks = scipy.stats.rankdata(np.concatenate([a, b], axis=-1), axis=-1)
    u = ranks[..., :n_a].sum(axis=-1) - n_a * (n_a + 1) / 2
    return u / (n_a * n_b)


def improvements(scores: dict[str, dict[str, np.ndarray]], draws: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """P(X > Y) for every ordered pair of policies: X → Y → {value, ci95, tasks}, averaged
    over the tasks both ride, each resample on ``draws`` (task → (reps, episodes) indices).
    Computed once per unordered pair: the two directions add up to 1, ties counted half."""
    names = list(scores)
    out: dict[str, dict[str, Any]] = {x: {} for x in names}
    for i, x in enumerate(names):
        for y in names[i + 1 :]:
            tasks = [t for t in scores[x] if t in scores[y]]
            if not tasks:
                continue
            p = float(np.mean([probability_of_improvement(scores[x][t], scores[y][t]) for t in tasks]))
            boot = np.mean(
                [probability_of_improvement(scores[x][t][draws[t]], scores[y][t][draws[t]]) for t in tasks], axis=0
            )
            lo, hi = percentile_interval(boot).tolist()
            out[x][y] = {"value": p, "ci95": [lo, hi], "tasks": tasks}
            out[y][x] = {"value": 1.0 - p, "ci95": [1.0 - hi, 1.0 - lo], "tasks": tasks}
    return out


def markdown(stats: dict[str, Any], names: Sequence[str]) -> str:
    """The optimality gaps, and P(row > column) for every pair."""
    lines = ["| policy | optimality gap [95 % CI] | " + " | ".join(f"P(> {n})" for n in names) + " |"]
    lines.append("|" + "---|" * (len(names) + 2))
    for x in names:
        g = stats["optimality_gap"][x]
        cells = []
        for y in names:
            p = stats["probability_of_improvement"].get(x, {}).get(y)
            cells.append("–" if p is None else f"{p['value']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}]")
        lines.append(f"| {x} | {g['value']:.2f} [{g['ci95'][0]:.2f}, {g['ci95'][1]:.2f}] | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def profile_figure(stats: dict[str, Any], title: str = "Performance profiles over the suite's tasks") -> bytes:
    """The performance profiles with their 95 % bands, as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    tau = np.array(stats["performance_profile"]["tau"])
    colors = plt.get_cmap("tab10").colors
    for i, (name, p) in enumerate(stats["performance_profile"]["policies"].items()):
        # Ten colours, then the same colours dashed, then dotted: no two policies look alike.
        color, style = colors[i % len(colors)], ("-", "--", ":")[i // len(colors) % 3]
        ax.plot(tau, p["profile"], label=name, lw=1.6, ls=style, color=color, drawstyle="steps-post")
        ax.fill_between(tau, p["ci95"][0], p["ci95"][1], color=color, alpha=0.15, lw=0, step="post")
    ax.set_xlabel("τ: fraction of the time limit ridden (and on track, on the reference)")
    ax.set_ylabel("fraction of episodes ridden ≥ τ")
    ax.set_ylim(0.0, 1.02)
    ax.set_xlim(0.0, 1.0)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()
