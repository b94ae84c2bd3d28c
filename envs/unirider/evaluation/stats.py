"""Uncertainty of the reported numbers: 95 % intervals, paired tests and the aggregate over
training seeds, in numpy alone (no scipy).

- A survival rate gets the **Wilson score interval** (``wilson``): unlike the normal (Wald)
  interval it stays inside [0, 1] and keeps its coverage near 0 and 1, where the rates here
  are (93 % of 100 episodes, 0 % for the split LQR).
- A mean over episodes gets a **percentile bootstrap** interval over the episodes
  (``bootstrap_means``), 10 000 resamples from a fixed seed, so a summary is reproducible.
- Two policies on the same episodes are compared **paired**: the survival difference gets
  **Newcombe's square-and-add interval for paired proportions** (``newcombe_paired``, Newcombe
  1998, Stat. Med. 17:2635, method 10; Fagerland, Lydersen & Laake 2017, ch. 8), built from the
  two Wilson intervals and the correlation of the pairs. It is closed form, consistent with the
  Wilson intervals shown next to it, and keeps its coverage with few discordant pairs, where a
  paired bootstrap over 100 episodes with 3 discordant pairs is a handful of atoms (and [0, 0]
  with none). The test of "no difference" is the **exact McNemar test** (``mcnemar_exact``): a
  two-sided binomial test of the discordant pairs against 1/2.
- Several training seeds of one method are summarised as rliable does (Agarwal et al. 2021):
  the **interquartile mean** over runs (``iqm``, the 25 % trimmed mean) with a **two-stage
  bootstrap** (``iqm_bootstrap``): runs resampled with replacement, and the test episodes
  resampled with replacement once per replicate, the same for every run and for the reference
  (they are the same riders). The interval so covers both the draw of training seeds and the
  draw of episodes. With 3 runs the IQM is the mean (no run is trimmed) and the interval is
  narrow by construction: read it with the per-seed rows.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

#: The standard normal quantile Φ⁻¹(0.975): every interval here is a 95 % one.
Z95 = 1.959963984540054

#: Bootstrap resamples, and the seed of their generator (fixed: the same data give the same
#: interval).
RESAMPLES = 10_000
BOOTSTRAP_SEED = 20_240_612

#: Resampled values held at once (a chunk of replicates × episodes).
_CHUNK_VALUES = 1_000_000


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``successes / n``."""
    if n < 1:
        return (math.nan, math.nan)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n = {n}], got {successes}")
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # Exact at the ends (the formula gives 0 and 1 up to rounding there).
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def paired_counts(x: np.ndarray, y: np.ndarray) -> tuple[int, int, int, int]:
    """(both, only x, only y, neither) of two boolean outcomes on the same episodes."""
    x, y = np.asarray(x, bool), np.asarray(y, bool)
    if x.shape != y.shape:
        raise ValueError(f"paired outcomes must have the same length, got {x.shape} and {y.shape}")
    return (int((x & y).sum()), int((x & ~y).sum()), int((~x & y).sum()), int((~x & ~y).sum()))


def newcombe_paired(a: int, b: int, c: int, d: int, z: float = Z95) -> tuple[float, float, float]:
    """(difference, lo, hi) of p₁ − p₂ = (b − c) / n for the paired table

    ====================  ===========  ===========
    \\                     2 succeeds   2 fails
    1 succeeds            a            b
    1 fails               c            d
    ====================  ===========  ===========

    by Newcombe's square-and-add (method 10), with his correction of the correlation φ
    (ad − bc is shrunk towards 0 by n/2 when positive)."""
    n = a + b + c + d
    if n < 1:
        return (math.nan, math.nan, math.nan)
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson(a + b, n, z)
    l2, u2 = wilson(a + c, n, z)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    phi = 0.0
    if margins > 0:
        cross = a * d - b * c
        if cross > n / 2:
            phi = (cross - n / 2) / math.sqrt(margins)
        elif cross < 0:
            phi = cross / math.sqrt(margins)
    diff = p1 - p2
    lo = diff - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = diff + math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return (diff, max(-1.0, lo), min(1.0, hi))


def mcnemar_exact(b: int, c: int) -> float:
    """The exact (conditional) McNemar p-value of ``b`` and ``c`` discordant pairs: two-sided
    binomial test of min(b, c) in b + c trials at 1/2; 1 when there are none."""
    m = b + c
    if m == 0:
        return 1.0
    tail = sum(math.comb(m, k) for k in range(min(b, c) + 1))
    # Exact integers up to the last step: no cancellation, whatever m.
    return min(1.0, 2 * tail / 2**m)


# --------------------------------------------------------------------------------------------
# Bootstrap
# --------------------------------------------------------------------------------------------


def resample_counts(n: int, resamples: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Chunks of (replicates, n) counts: how often each of ``n`` episodes is drawn in each
    replicate (n draws with replacement). The chunking depends on ``n`` only, so the same
    ``n``, ``resamples`` and generator give the same counts."""
    rows = max(1, _CHUNK_VALUES // n)
    for start in range(0, resamples, rows):
        k = min(rows, resamples - start)
        idx = rng.integers(0, n, size=(k, n))
        flat = (np.arange(k)[:, None] * n + idx).ravel()
        yield np.bincount(flat, minlength=k * n).reshape(k, n).astype(np.float64)


def percentile_interval(samples: np.ndarray) -> np.ndarray:
    """(2, …) the 2.5 and 97.5 percentiles along axis 0, over the finite replicates only
    (NaN where none is)."""
    samples = np.asarray(samples, np.float64)
    out = np.full((2, *samples.shape[1:]), np.nan)
    flat, res = samples.reshape(len(samples), -1), out.reshape(2, -1)
    for j in range(flat.shape[1]):
        v = flat[:, j][np.isfinite(flat[:, j])]
        if len(v):
            res[:, j] = np.percentile(v, [2.5, 97.5])
    return out


def bootstrap_means(values: np.ndarray, resamples: int = RESAMPLES, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """(resamples, k) bootstrap replicates of the column means of ``values`` (n episodes × k),
    each mean over the finite entries of its resample (as the summary's means are)."""
    values = np.asarray(values, np.float64)
    if values.ndim == 1:
        values = values[:, None]
    finite = np.isfinite(values)
    filled = np.where(finite, values, 0.0)
    rng = np.random.default_rng(seed)
    parts = []
    for w in resample_counts(len(values), resamples, rng):
        with np.errstate(invalid="ignore", divide="ignore"):
            parts.append((w @ filled) / (w @ finite))
    return np.concatenate(parts)


def iqm(scores: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean along ``axis``: the mean of the middle values after cutting
    ⌊n/4⌋ from each end (rliable's ``trim_mean(·, 0.25)``)."""
    s = np.sort(np.asarray(scores, np.float64), axis=axis)
    n = s.shape[axis]
    cut = int(0.25 * n)
    return np.take(s, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def iqm_bootstrap(
    scores: np.ndarray, reference: np.ndarray | None = None, resamples: int = RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> dict[str, float | list[float]]:
    """The IQM over runs of each run's mean score, with its two-stage bootstrap interval.

    ``scores``: (runs, episodes), run r's score on each test episode (1/0 for survival);
    ``reference``: (episodes,), a reference policy's score on the same episodes: then the
    difference IQM − reference mean is bootstrapped on the same resampled episodes (paired).
    """
    scores = np.asarray(scores, np.float64)
    runs, n = scores.shape
    rng = np.random.default_rng(seed)
    run_draws = rng.integers(0, runs, size=(resamples, runs))
    stats, diffs = [], []
    start = 0
    for w in resample_counts(n, resamples, rng):
        k = len(w)
        per_run = (w @ scores.T) / n  # (k, runs): each run's mean on the resampled episodes
        picked = np.take_along_axis(per_run, run_draws[start : start + k], axis=1)
        stats.append(iqm(picked, axis=1))
        if reference is not None:
            diffs.append(stats[-1] - (w @ np.asarray(reference, np.float64)) / n)
        start += k
    point = float(iqm(scores.mean(axis=1)))
    out: dict[str, float | list[float]] = {
        "iqm": point,
        "iqm_ci95": percentile_interval(np.concatenate(stats)).tolist(),
    }
    if reference is not None:
        out["iqm_difference"] = point - float(np.mean(reference))
        out["iqm_difference_ci95"] = percentile_interval(np.concatenate(diffs)).tolist()
    return out
