"""The measures of an episode (one CSV row), their summary over a policy's episodes, and a
policy's episodes measured (``evaluate_policy``: what every evaluation command runs).

Every rate and mean of the summary comes with its 95 % interval (``<key>_ci95`` = [lo, hi],
right after the key): the survival rate's is Wilson's, the means' (and the crossing rate's, a
ratio of sums) a percentile bootstrap over the episodes with a fixed seed (``unirider.evaluation.stats``).
Extremes (max, min, peak) and counts get none: a bootstrap never exceeds the sample's extreme,
so it would say nothing about the tail.
"""

from __future__ import annotations

import contextlib
import csv
import functools
from array import array
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import unirider
from unirider._core import OBSERVATION_FIELDS
from unirider.evaluation.pedalling import pedalling
from unirider.evaluation.policies import Policy
from unirider.evaluation.rollouts import TAU_NAMES, ChunkExecutor, Episode, chunk_results, progress_bar
from unirider.evaluation.stats import bootstrap_means, percentile_interval, wilson
from unirider.evaluation.streams import TEST_SEED

#: The speed error θ̇w − ω_ref in the observation (a base entry: the same in every layout).
OBS_SPEED_ERROR = [f["name"] for f in OBSERVATION_FIELDS if f["block"] == "base"].index("speed_error")


#: The window after a change of the reference speed (task ``track``) whose speed error
#: ``change_speed_rmse`` measures (s), and the quiet time that separates two changes (a ramp's
#: grid moves come closer together than this, and count as one change).
CHANGE_WINDOW = 2.0
CHANGE_GAP = 1.0


def change_mask(ep: Episode) -> np.ndarray:
    """(T+1,) the rows within ``CHANGE_WINDOW`` of the start of a change of the reference speed."""
    omega = ep.col("omega_ref")
    mask = np.zeros(len(omega), bool)
    window = round(CHANGE_WINDOW / ep.control_period)
    for first, _ in reference_changes(omega, ep.control_period):
        mask[first : first + window] = True
    return mask


#: What following the reference means (``tracking_lost``): from ``TRACK_SETTLE`` s after each
#: change of the reference is complete (and after the reset) until the next one starts, the
#: ground speed averaged over ``TRACK_WINDOW`` s stays within ``TRACK_TOLERANCE`` m/s of the
#: reference. The numbers come from the references' settling on ``track`` (docs/results.md,
#: "Following the reference", 200 episodes): of the changes they survive and settle,
#: the trim LQR brings the averaged speed within 0.3 m/s of a new reference in 0.24 s or less
#: at the 90th percentile, the planner in 1.1 s (ramps) and 1.4 s (steps); 2 s leaves a margin
#: (a change of speed needs a lean first: the rider tips the way it will go before the wheel
#: can follow). Within 0.1 m/s the planner never settles after a quarter of its changes: the
#: band is what a controller that tracks holds, not what the best one does at its best.
TRACK_SETTLE = 2.0
TRACK_WINDOW = 0.5
TRACK_TOLERANCE = 0.3


def reference_changes(omega: np.ndarray, control_period: float) -> list[tuple[int, int]]:
    """(first row, last row) of each change of the reference speed along ``omega`` (T+1,): its
    grid moves closer together than ``CHANGE_GAP`` (a ramp's) make one change."""
    changes: list[tuple[int, int]] = []
    gap = CHANGE_GAP / control_period
    for k in (np.flatnonzero(omega[1:] != omega[:-1]) + 1).tolist():
        if changes and k - changes[-1][1] <= gap:
            changes[-1] = (changes[-1][0], k)
        else:
            changes.append((k, k))
    return changes


def tracking_lost(speed_error: np.ndarray, omega: np.ndarray, control_period: float) -> float | None:
    """The time (s) the rider is first off the reference (its speed averaged over the last
    ``TRACK_WINDOW`` s beyond ``TRACK_TOLERANCE`` of it, module constants), or None: its
    ``speed_error`` (T+1,), ground speed − reference (m/s), checked over each quiet stretch,
    from ``TRACK_SETTLE`` s after the reset and after each change of ``omega`` (T+1,) until
    the next change starts."""
    n = len(speed_error)
    window = max(1, round(TRACK_WINDOW / control_period))
    if n < window:
        return None
    # means[i]: the mean error over rows i … i + window − 1.
    sums = np.concatenate([[0.0], np.cumsum(speed_error)])
    means = (sums[window:] - sums[:-window]) / window
    settle = round(TRACK_SETTLE / control_period)
    changes = reference_changes(omega, control_period)
    quiet_from = [0] + [last for _, last in changes]
    quiet_to = [first for first, _ in changes] + [n]
    for start, end in zip(quiet_from, quiet_to, strict=True):
        checked = means[start + settle : max(start + settle, end - window + 1)]
        off = np.flatnonzero(np.abs(checked) > TRACK_TOLERANCE)
        if len(off):  # the time at the end of the first window off the reference
            return (start + settle + int(off[0]) + window - 1) * control_period
    return None


def crossings(ep: Episode) -> int:
    """MBP/CP crossings of the episode, counted by the environment beside the step."""
    return int(ep.stats["crossings"])


def episode_metrics(model: unirider.Model, ep: Episode) -> dict[str, Any]:
    """The per-episode metrics (one CSV row)."""
    theta_s = ep.states[:, 1]
    tau = ep.tau if ep.steps else np.zeros((1, 3))
    r_w = model.params["r_w"] if ep.r_w is None else ep.r_w
    r_p = (ep.params or model.params)["r_p"]
    speed_err = r_w * ep.obs[:, OBS_SPEED_ERROR].astype(np.float64)
    distance = r_w * abs(ep.states[-1, 0] - ep.states[0, 0])
    # Work (Σ τ·Δψ over every physics sub-step) and the trim error (against the reward's own
    # trim) are the environment's: nothing is re-derived from the recorded states here.
    abs_work, net_work = ep.stats["work_abs"], ep.stats["work_net"]
    d_tau = np.diff(tau, axis=0) if len(tau) > 1 else np.zeros((1, 3))
    d_act = np.diff(ep.actions, axis=0) if ep.steps > 1 else np.zeros((1, 3))
    pedals = np.stack([ep.col("pedal_force_L"), ep.col("pedal_force_R")], axis=1)
    after_change = change_mask(ep)
    lost = tracking_lost(speed_err, ep.col("omega_ref"), ep.control_period)
    survived = bool(ep.truncated and not ep.terminated)
    m: dict[str, Any] = {
        "episode": ep.index,
        "seed": ep.seed,
        "policy": ep.policy,
        "survived": survived,
        # Survived, and followed the reference throughout (``tracking_lost``): task track's success.
        "tracked": survived and lost is None,
        "length_s": ep.length_s,
        # Ridden and on the reference: until the fall or until it first left the reference.
        "tracked_s": ep.length_s if lost is None else min(lost, ep.length_s),
        "termination": ep.termination,
        "return": float(ep.rewards.sum()),
        "omega_ref": float(ep.col("omega_ref")[0]),
        "mean_abs_theta_s": float(np.mean(np.abs(theta_s))),
        "max_abs_theta_s": float(np.max(np.abs(theta_s))),
        "mean_abs_theta_s_err": ep.stats["mean_abs_theta_s_error"],
        "mean_abs_theta_b": float(np.mean(np.abs(ep.states[:, 3]))),
        "max_abs_cp": float(np.max(np.abs(ep.col("cp")))),
        "crossings": crossings(ep),
        "crossings_per_s": crossings(ep) / ep.length_s if ep.steps else 0.0,
        "speed_rmse": float(np.sqrt(np.mean(speed_err**2))),
        # NaN where the reference never changes (every task but track).
        "change_speed_rmse": float(np.sqrt(np.mean(speed_err[after_change] ** 2)))
        if after_change.any()
        else float("nan"),
        "distance_m": float(distance),
        "work_abs_J": abs_work,
        "work_net_J": net_work,
        "work_per_m": abs_work / distance if distance > 0.1 else float("nan"),
        "min_f_saddle": float(np.min(ep.col("f_saddle"))),
        "min_pedal_force": float(np.min(pedals)),
        "pedal_violations": int((ep.col("pedal_violation")[1:] > 0).sum()),
        "violation_substeps": int(ep.stats["violation_substeps"]),
        "action_altered_frac": float(ep.col("action_altered")[1:].mean()) if ep.steps else 0.0,
        "action_rate": float(np.mean(np.abs(d_act))),
        **pedalling(
            ep.states[:, 0],
            np.stack([ep.col("crank_torque_L"), ep.col("crank_torque_R")], axis=1),
            np.stack([ep.col("pedal_total_L"), ep.col("pedal_total_R")], axis=1),
            r_p,
        ),
    }
    for u, name in enumerate(TAU_NAMES):
        m[f"mean_abs_{name}"] = float(np.mean(np.abs(tau[:, u])))
        m[f"peak_abs_{name}"] = float(np.max(np.abs(tau[:, u])))
        # The largest torque of any sub-step (the pedal rule may vary it within a step).
        m[f"peak_substep_{name}"] = ep.stats[f"peak_{name}"]
        m[f"rms_{name}"] = float(np.sqrt(np.mean(tau[:, u] ** 2)))
        # Step-to-step change of the applied torque: large values mean chatter.
        m[f"rate_rms_{name}"] = float(np.sqrt(np.mean(d_tau[:, u] ** 2)))
    return m


def chunk_metrics(params: dict | None, episodes: Sequence[Episode]) -> list[dict[str, Any]]:
    """The rows of a chunk of episodes of the model with ``params`` (what the evaluation keeps
    of a chunk, wherever it ran: ``rollouts.chunk_results``)."""
    model = unirider.Model(params)
    return [episode_metrics(model, ep) for ep in episodes]


class EpisodeRows(Sequence[dict[str, Any]]):
    """Episode rows (``episode_metrics``' dicts, all with the same keys) stored by column: a
    float column as 8 bytes an episode, any other as a list (of shared objects, mostly: the
    policy, the seed, the termination). What an evaluation keeps of its episodes once their
    trajectories are gone; ``summarize`` and ``compare.from_rows`` read it column by column."""

    def __init__(self, rows: Iterable[dict[str, Any]] = ()) -> None:
        self._columns: dict[str, array | list[Any]] = {}
        self._len = 0
        self.extend(rows)

    def append(self, row: dict[str, Any]) -> None:
        if not self._columns:
            self._columns = {k: array("d") if type(v) is float else [] for k, v in row.items()}
        if row.keys() != self._columns.keys():
            raise ValueError(f"an episode row with the keys {list(row)} among rows with {list(self._columns)}")
        for key, value in row.items():
            col = self._columns[key]
            if isinstance(col, array) and type(value) is not float:
                col = self._columns[key] = list(col)  # a float column with another value: keep it as it is
            col.append(value)
        self._len += 1

    def extend(self, rows: Iterable[dict[str, Any]]) -> None:
        for row in rows:
            self.append(row)

    def column(self, key: str) -> list[Any]:
        """One entry of every row, in order (the values appended: floats as floats)."""
        col = self._columns[key]
        return col.tolist() if isinstance(col, array) else list(col)

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, i: int) -> dict[str, Any]:  # type: ignore[override]
        if not -self._len <= i < self._len:
            raise IndexError(f"episode row {i} of {self._len}")
        return {k: col[i] for k, col in self._columns.items()}

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (self[i] for i in range(self._len))


def column(rows: Sequence[dict[str, Any]], key: str) -> list[Any]:
    """``key`` of every row: a column of ``EpisodeRows``, or read from row dicts."""
    return rows.column(key) if isinstance(rows, EpisodeRows) else [r[key] for r in rows]


#: The summary's means over episodes → the episode column they average (the bootstrapped ones).
MEANS: dict[str, str] = {
    "mean_length_s": "length_s",
    "mean_return": "return",
    **{
        k: k
        for k in (
            "mean_abs_theta_s",
            "mean_abs_theta_s_err",
            "mean_abs_theta_b",
            "speed_rmse",
            "work_per_m",
            "action_altered_frac",
            "action_rate",
            "downstroke_work_frac",
            "force_effectiveness",
        )
    },  # fmt: skip
    **{f"{kind}_{n}": f"{kind}_{n}" for n in TAU_NAMES for kind in ("mean_abs", "rms", "rate_rms")},
}


def intervals(rows: Sequence[dict[str, Any]]) -> dict[str, list[float]]:
    """``<summary key>_ci95`` of the survival rate (Wilson), of every mean in ``MEANS`` and of
    the crossing rate (bootstrap over episodes, all keys on the same resamples)."""
    survived = sum(bool(s) for s in column(rows, "survived"))
    tracked = sum(bool(s) for s in column(rows, "tracked"))
    out = {
        "survival_rate_ci95": list(wilson(survived, len(rows))),
        "tracking_rate_ci95": list(wilson(tracked, len(rows))),
    }
    columns = [*MEANS.values(), "crossings", "length_s"]
    values = np.column_stack([np.array(column(rows, c), np.float64) for c in columns])
    reps = bootstrap_means(values)
    # Crossings per second: total crossings over total time, the ratio of the two means.
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(reps[:, -1] > 0, reps[:, -2] / reps[:, -1], 0.0)
    bounds = percentile_interval(np.column_stack([reps[:, : len(MEANS)], rate]))
    for j, key in enumerate([*MEANS, "crossings_per_s"]):
        out[f"{key}_ci95"] = bounds[:, j].tolist()
    return out


def with_intervals(summary: dict[str, Any], cis: dict[str, list[float]]) -> dict[str, Any]:
    """``summary`` with each ``<key>_ci95`` right after its key (``survival_ci95`` after the
    survival rate)."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        out[key] = value
        if f"{key}_ci95" in cis:
            out["survival_ci95" if key == "survival_rate" else f"{key}_ci95"] = cis[f"{key}_ci95"]
    return out


def summarize(rows: Sequence[dict[str, Any]], with_ci: bool = True) -> dict[str, Any]:
    """Aggregates the episode rows of one policy (the keys of ``summary.json``); with their
    95 % intervals unless ``with_ci`` is false. ``rows``: row dicts or ``EpisodeRows`` (the
    same numbers, summed in the same order)."""

    def mean(key: str) -> float:
        v = np.array(column(rows, key), float)
        v = v[np.isfinite(v)]
        return float(v.mean()) if len(v) else float("nan")

    def peak(key: str) -> float:
        return float(max(column(rows, key)))

    total_time = sum(column(rows, "length_s"))
    reasons: dict[str, int] = {}
    for end in column(rows, "termination"):
        reasons[end] = reasons.get(end, 0) + 1
    s: dict[str, Any] = {
        "episodes": len(rows),
        "survival_rate": mean("survived"),
        "tracking_rate": mean("tracked"),
        "mean_length_s": mean("length_s"),
        "mean_return": mean("return"),
        "mean_abs_theta_s": mean("mean_abs_theta_s"),
        "max_abs_theta_s": peak("max_abs_theta_s"),
        "mean_abs_theta_s_err": mean("mean_abs_theta_s_err"),
        "mean_abs_theta_b": mean("mean_abs_theta_b"),
        "max_abs_cp": peak("max_abs_cp"),
        "crossings_per_s": sum(column(rows, "crossings")) / total_time if total_time else 0.0,
        "speed_rmse": mean("speed_rmse"),
        "work_per_m": mean("work_per_m"),
        "min_f_saddle": float(min(column(rows, "min_f_saddle"))),
        "min_pedal_force": float(min(column(rows, "min_pedal_force"))),
        "pedal_violations": int(sum(column(rows, "pedal_violations"))),
        "action_altered_frac": mean("action_altered_frac"),
        "action_rate": mean("action_rate"),
        # Over the episodes that pedalled a whole revolution (``pedalling``); NaN where none did.
        "downstroke_work_frac": mean("downstroke_work_frac"),
        "force_effectiveness": mean("force_effectiveness"),
        "terminations": reasons,
    }
    # Only where the reference changes (task track): elsewhere there is nothing to measure.
    if np.isfinite(np.array(column(rows, "change_speed_rmse"), float)).any():
        s["change_speed_rmse"] = mean("change_speed_rmse")
    for name in TAU_NAMES:
        s[f"mean_abs_{name}"] = mean(f"mean_abs_{name}")
        s[f"peak_abs_{name}"] = peak(f"peak_abs_{name}")
        s[f"rms_{name}"] = mean(f"rms_{name}")
        s[f"rate_rms_{name}"] = mean(f"rate_rms_{name}")
    return with_intervals(s, intervals(rows)) if with_ci else s


def chunk_rows_and_kept(
    params: dict | None, keep: frozenset[int], episodes: Sequence[Episode]
) -> tuple[list[dict[str, Any]], list[Episode]]:
    """A chunk's rows (``chunk_metrics``) and its episodes whose index is in ``keep``, whole
    (a recording's episodes: they come back from wherever the chunk ran)."""
    return chunk_metrics(params, episodes), [ep for ep in episodes if ep.index in keep]


def evaluate_policy(
    policy: Policy,
    task: str = "ride",
    episodes: int = 100,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    progress: bool = True,
    first: int = 0,
    csv_path: Path | None = None,
    executor: ChunkExecutor | None = None,
    recording: Any | None = None,
    label: str | None = None,
) -> tuple[dict[str, Any], EpisodeRows]:
    """(summary, per-episode rows) of one policy on episodes first … first + episodes − 1 of
    ``seed``, run in chunks of riders (``rollouts.chunk_results``, here or on ``executor``).
    Each chunk's rows are written to ``csv_path`` (if given; the text ``tables.csv_text``
    makes of all the rows) as the chunk ends, and the episodes a ``recording`` wants
    (``recording.EpisodeRecording``: its ``episodes``) to it; its trajectories are dropped
    before the next chunk runs. ``label``: the progress bar's (default the policy's name)."""
    rows = EpisodeRows()
    keep = frozenset(recording.episodes) if recording is not None else frozenset()
    model = unirider.Model(params) if recording is not None else None
    with contextlib.ExitStack() as files:
        f = files.enter_context(open(csv_path, "w", newline="")) if csv_path is not None else None
        writer: csv.DictWriter | None = None
        bar = files.enter_context(progress_bar(f"{label or policy.name} ({episodes} episodes)", progress))
        reduce = functools.partial(chunk_rows_and_kept, params, keep)
        chunks = chunk_results(
            reduce, policy, task, episodes, seed, first, num_threads, config, params, bar, None, executor
        )
        for chunk, kept in chunks:
            for ep in kept:
                recording.add(ep, model)
            del kept
            if f is not None:
                if writer is None:
                    writer = csv.DictWriter(f, fieldnames=list(chunk[0]))
                    writer.writeheader()
                writer.writerows(chunk)
                f.flush()  # on disk as the chunk ends (the file is in the staging folder until the end)
            rows.extend(chunk)
    return summarize(rows), rows
