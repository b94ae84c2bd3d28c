"""The suite: every task's test episodes for every policy, one table and one score.

    python -m unirider.evaluation suite --policy agent:ppo-ride --policy runs/ppo/best_model.zip \\
        --out results/suite

Each policy rides the same held-out test episodes (200 per task by default) of each task of
``SUITE_TASKS`` and the recovery curve (``unirider.evaluation.push_curve``), beside the
references (``SUITE_REFERENCES``: the trim LQR, the paper's split LQR, the orbit LQR and the
planner around the nominal of each speed, ``mpc_by_speed``), each with a progress bar per
policy and task. An episode's **success** is survival, and on ``track`` survival while
following the reference (``metrics.tracking_lost``: from 2 s after each change, the speed
within 0.3 m/s of it). The table gives per task: survival and success with their Wilson 95 %
intervals, the speed RMSE (``track``: also within 2 s of each change of the reference,
``change_speed_rmse``), the torque-step RMS (the RMS change of the applied torque from one
control step to the next, mean of the three actuators), MBP/CP crossings per second; per policy
the push tolerance and its wall time; and the **normalized score** per task,

    (success − success of the floor) / (survivable − success of the floor),

the trim LQR the floor (``--floor trim_lqr``; a reference is found among the policies by any
of its names, ``lqr`` too) and the ceiling the fraction of the episodes that can
be ridden at all: an episode is survivable when a reference rides it here or in the shipped
ceiling table (``unirider.evaluation.ceiling``, which holds the planner's larger budgets). A
policy exceeds 1 only by riding episodes no reference rides: their count is ``beyond`` (the
episodes' indices in the JSON). The score comes with a percentile bootstrap interval over the
episodes (resampled together for every policy and the ceiling: they are the same riders), and
its interquartile mean over the tasks (IQM, with the interval of the same resamples). A task
where floor and ceiling agree scores NaN (nothing to normalize by) and is left out of the IQM.
Beside them, rliable's performance profiles, optimality gaps and the probability of improvement
of every pair (``unirider.evaluation.aggregate``), on the fraction of each episode ridden.

**A policy that cannot ride a task** is reported "n/a" there with the reason, never a 0: the
orbit LQR (``orbit_lqr``) has orbits for wheel speeds of 1–100 rad/s only, so it cannot stand
still (``balance``) or follow ``track`` down to 0 m/s. It is n/a exactly where the task's batch
cannot be built with the policy's in-batch controller but can without it (``cannot_ride``); any
other error still stops the suite. An n/a task has no score for that policy and is left out of
its IQM (the IQM's tasks are listed beside it); where the floor is n/a, the task has no score
for anyone.

**The held-out test stream** (``ceiling.task_config``): every episode draws its rider's body
from the whole supported range (heights 1.15–2.10 m, masses 20–150 kg, on a 6 × 6 grid), which
no shipped training recipe uses (``cruise`` keeps the default body), and ``push`` draws
impulses from the whole range of the recovery curve (0–40 N·s, where the training default is
0–20). The score so measures generalization, as the randomized second phase of the
musculoskeletal challenges does. The episodes are those of ``--stream test`` (the default) or
``--seed``.

Writes ``suite.json`` (policy → task → summary; the ceiling, scores, tolerance, the rliable
statistics ``performance_profile``, ``optimality_gap``, ``probability_of_improvement``),
``suite.md`` (the table), ``suite_settings.json`` (the settings and the wall time per policy,
which the printed table shows too), ``profiles.png`` and the recovery curve's files, together
under the rule of every ``--out`` (``unirider.evaluation.outputs``).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unirider.evaluation import aggregate, cluster
from unirider.evaluation.agents import limit_torch_threads, load_all
from unirider.evaluation.aggregate import profile_figure, require_rliable, statistics
from unirider.evaluation.ceiling import (
    SUCCESS,
    SUITE_BODIES,
    SUITE_TASKS,
    cannot_ride,
    shipped_survivable,
    success_column,
    task_config,
)
from unirider.evaluation.metrics import evaluate_policy
from unirider.evaluation.outputs import claim_out, json_text, write_files
from unirider.evaluation.policies import Policy, find_name, is_baseline
from unirider.evaluation.push_curve import (
    CURVE_FILES,
    IMPULSES,
    check_curve,
    check_impulses,
    curve,
    figure,
    parse_impulses,
    tolerance_text,
)
from unirider.evaluation.push_curve import markdown as curve_markdown
from unirider.evaluation.recording import (
    DEFAULT_EPISODES,
    EpisodeRecording,
    add_rerun_args,
    check_recording_path,
    require_rerun,
)
from unirider.evaluation.rollouts import ChunkExecutor, add_progress_arg, episode_batch
from unirider.evaluation.stats import BOOTSTRAP_SEED, iqm, percentile_interval, resample_counts, wilson
from unirider.evaluation.streams import (
    TEST_SEED,
    add_stream_args,
    check_episodes,
    chosen_seed,
    episode_span,
    int_at_least,
)
from unirider.evaluation.tables import interval_text

#: The references whose rides make an episode survivable (the score's ceiling; with the
#: shipped table's, ``unirider.evaluation.ceiling``), each a row of the table: the trim LQR,
#: the paper's split LQR, the orbit LQR and the planner around the trim LQR at rest and the
#: orbit LQR where it rides, with the budget a push needs (``policies.PLANNERS``: at or above
#: every agent on every task, docs/results.md).
SUITE_REFERENCES = ("trim_lqr", "split_lqr", "orbit_lqr", "mpc_by_speed")
#: Test episodes per task: enough that a 5-point difference in success is outside the
#: paired intervals (docs/results.md).
DEFAULT_EPISODES_PER_TASK = 200
#: Bootstrap resamples of the scores.
SCORE_RESAMPLES = 2000
#: What ``suite`` writes into ``--out``.
SUITE_FILES = ("suite.json", "suite.md", "suite_settings.json", "profiles.png", *CURVE_FILES)


def torque_step_rms(summary: dict[str, Any]) -> float:
    """The mean over the three actuators of the RMS step-to-step change of the applied torque."""
    return float(np.mean([summary[f"rate_rms_{n}"] for n in ("tau_b", "tau_tL", "tau_tR")]))


def scores(
    success: dict[str, dict[str, np.ndarray]],
    floor: str,
    survivable: dict[str, np.ndarray],
    resamples: int = SCORE_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    unavailable: dict[str, dict[str, str]] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per task of ``success`` (task → policy → (episodes,) bools): each policy's normalized
    score (module doc) against ``floor`` and the task's ``survivable`` episodes (task →
    (episodes,) bools), with its bootstrap interval, the episodes resampled together for all
    policies and the ceiling; the episodes it rides that are not survivable (``beyond``); and
    per policy the IQM over tasks on the same resamples. NaN where floor and ceiling agree.
    ``unavailable`` (task → policy → reason): the policies that cannot ride a task, absent from
    its ``success``; their score there is NaN with ``"n/a"`` the reason, and so is everyone's
    where the floor is among them."""
    unavailable = unavailable or {}
    per_task: dict[str, dict[str, Any]] = {}
    reps: dict[str, list[np.ndarray]] = {}

    def not_available(task: str, p: str, reason: str) -> None:
        per_task[task][p] = {"score": math.nan, "score_ci95": [math.nan, math.nan], "n/a": reason}
        reps.setdefault(p, []).append(np.full(resamples, np.nan))

    for i, (task, by_policy) in enumerate(success.items()):
        missing = unavailable.get(task, {})
        per_task[task] = {}
        if floor in missing:
            for p in [*by_policy, *missing]:
                not_available(task, p, missing.get(p, f"{floor} (the score's floor) is n/a"))
            continue
        ceiling = survivable[task].astype(np.float64)
        n = len(ceiling)
        rng = np.random.default_rng(seed + i)
        w = np.concatenate(list(resample_counts(n, resamples, rng)))  # (resamples, n) counts
        rate = {p: s.astype(np.float64) for p, s in by_policy.items()}
        lo, hi = rate[floor].mean(), ceiling.mean()
        lo_r, hi_r = w @ rate[floor] / n, w @ ceiling / n
        for p, reason in missing.items():
            not_available(task, p, reason)
        for p, r in rate.items():
            with np.errstate(invalid="ignore", divide="ignore"):
                point = (r.mean() - lo) / (hi - lo) if hi != lo else math.nan
                rep = np.where(hi_r != lo_r, (w @ r / n - lo_r) / (hi_r - lo_r), np.nan)
            finite = rep[np.isfinite(rep)]
            ci = percentile_interval(finite).tolist() if len(finite) and not math.isnan(point) else [math.nan, math.nan]
            beyond = np.flatnonzero(by_policy[p] & ~survivable[task]).tolist()
            per_task[task][p] = {
                "score": float(point),
                "score_ci95": ci,
                "beyond": len(beyond),
                "beyond_episodes": beyond,
            }
            reps.setdefault(p, []).append(rep if not math.isnan(point) else np.full(resamples, np.nan))
    aggregate = {}
    for p, rs in reps.items():
        tasks = [t for t in per_task if not math.isnan(per_task[t][p]["score"])]
        if not tasks:
            aggregate[p] = {"iqm": math.nan, "iqm_ci95": [math.nan, math.nan], "tasks": []}
            continue
        stack = np.stack([r for r, t in zip(rs, per_task, strict=True) if t in tasks], axis=1)  # (resamples, tasks)
        # A resample where a task's floor and ceiling tie gives that task no score: left out.
        ok = np.isfinite(stack).all(axis=1)
        point = float(iqm(np.array([per_task[t][p]["score"] for t in tasks])))
        aggregate[p] = {
            "iqm": point,
            "iqm_ci95": percentile_interval(iqm(stack[ok], axis=1)).tolist() if ok.any() else [math.nan] * 2,
            "tasks": tasks,
        }
    return {"tasks": per_task, "iqm": aggregate}


def _score_text(s: dict[str, Any]) -> str:
    if "n/a" in s:
        return "n/a"
    if math.isnan(s["score"]):
        return "–"
    lo, hi = s["score_ci95"]
    return f"{s['score']:.2f} [{lo:.2f}, {hi:.2f}]"


def _success_text(task: str, s: dict[str, Any]) -> str:
    if "n/a" in s:
        return "n/a"
    if task in SUCCESS:
        return interval_text(s["tracking_rate"], s.get("tracking_rate_ci95"), 0, 100, " %")
    return interval_text(s["survival_rate"], s.get("survival_ci95"), 0, 100, " %")


def _percent(s: dict[str, Any], key: str) -> str:
    """A pedalling measure (``unirider.evaluation.pedalling``) with its interval, in %; "–"
    where no episode pedalled a whole revolution."""
    value = s.get(key)
    if value is None or not math.isfinite(value):
        return "–"
    return interval_text(value, s.get(f"{key}_ci95"), 0, 100, "")


def _iqm_text(a: dict[str, Any]) -> str:
    return "–" if math.isnan(a["iqm"]) else f"{a['iqm']:.2f} [{a['iqm_ci95'][0]:.2f}, {a['iqm_ci95'][1]:.2f}]"


def markdown(result: dict[str, Any]) -> str:
    """One row per policy and task, then one per policy with its tolerance, IQM and wall time."""
    head = (
        "| policy | task | survival [95 % CI] | success [95 % CI] | speed RMSE (m/s) | after a change (m/s) "
        "| torque-step RMS (N·m) | crossings/s | downstroke work (%) | effectiveness (%) "
        "| normalized score [95 % CI] | beyond the ceiling |\n|" + "---|" * 12
    )
    lines = [head]
    for name, tasks in result["summary"].items():
        for task, s in tasks.items():
            if "n/a" in s:
                lines.append(f"| {name} | {task} | n/a: {s['n/a']} | n/a | – | – | – | – | – | – | n/a | – |")
                continue
            survival = interval_text(s["survival_rate"], s.get("survival_ci95"), 0, 100, " %")
            change = f"{s['change_speed_rmse']:.3f}" if "change_speed_rmse" in s else "–"
            score = result["scores"]["tasks"][task][name]
            lines.append(
                f"| {name} | {task} | {survival} | {_success_text(task, s)} | {s['speed_rmse']:.3f} | {change} "
                f"| {torque_step_rms(s):.2f} | {s['crossings_per_s']:.2f} | {_percent(s, 'downstroke_work_frac')} "
                f"| {_percent(s, 'force_effectiveness')} | {_score_text(score)} "
                f"| {score.get('beyond', '–')} |"
            )
    wall = result.get("wall_s")
    lines += ["", "| policy | push tolerance | IQM of the normalized scores [95 % CI] (tasks) |" + _wall_head(wall)]
    lines.append("|---|---|---|" + ("---|" if wall else ""))
    for name in result["summary"]:
        a = result["scores"]["iqm"][name]
        tolerance = tolerance_text(result["push_curve"][name]["tolerance"])
        lines.append(f"| {name} | {tolerance} | {_iqm_text(a)} ({', '.join(a['tasks'])}) |" + _wall_cell(wall, name))
    return "\n".join(lines)


def _wall_head(wall: dict[str, float] | None) -> str:
    return " wall time (s) |" if wall else ""


def _wall_cell(wall: dict[str, float] | None, name: str) -> str:
    return f" {wall[name]:.0f} |" if wall else ""


def compact(result: dict[str, Any]) -> str:
    """The headline: one row per policy, its success per task (``track``: survived and on the
    reference), push tolerance and IQM; then the survivable episodes (the score's 1)."""
    tasks = list(next(iter(result["summary"].values())))
    lines = [
        "| policy | " + " | ".join(f"{t} (tracked)" if t in SUCCESS else t for t in tasks)
        + " | push tolerance | IQM of the scores [95 % CI] |" + _wall_head(result.get("wall_s")),
        "|" + "---|" * (len(tasks) + 3 + bool(result.get("wall_s"))),
    ]  # fmt: skip
    for name, by_task in result["summary"].items():
        cells = [_success_text(t, s) for t, s in by_task.items()]
        tolerance = tolerance_text(result["push_curve"][name]["tolerance"])
        iqm_text = _iqm_text(result["scores"]["iqm"][name])
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {tolerance} | {iqm_text} |"
            + _wall_cell(result.get("wall_s"), name)
        )
    ceiling = result["ceiling"]
    cells = [interval_text(ceiling[t]["survivable_rate"], ceiling[t]["survivable_ci95"], 0, 100, " %") for t in tasks]
    last = " – |" if result.get("wall_s") else ""
    lines.append("| survivable (the score's 1) | " + " | ".join(cells) + " | – | 1.00 |" + last)
    return "\n".join(lines)


def suite(
    policies: Sequence[str | Policy],
    episodes: int = DEFAULT_EPISODES_PER_TASK,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    out: str | Path | None = None,
    floor: str = "trim_lqr",
    references: Sequence[str] = SUITE_REFERENCES,
    curve_episodes: int | None = None,
    impulses: Sequence[float] = IMPULSES,
    tasks: Sequence[str] = SUITE_TASKS,
    bodies: dict[str, Any] | None = SUITE_BODIES,
    overwrite: bool = False,
    trust: bool = False,
    progress: bool = False,
    quiet: bool = False,
    executor: ChunkExecutor | None = None,
    rerun: str | Path | None = None,
    rerun_episodes: int = DEFAULT_EPISODES,
) -> dict[str, Any]:
    """Runs the suite; the floor and the ``references`` (whose rides make the episodes
    survivable, with the shipped ceiling table's) are evaluated too where not among
    ``policies``; ``executor``: run the chunks there (``cluster.RayExecutor``), recorded in
    the settings; ``rerun``: also write the first ``rerun_episodes`` episodes of every policy
    and task into that Rerun recording (``unirider.evaluation.recording``)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    check_episodes(seed, 0, episodes)
    unknown = [t for t in tasks if t not in SUITE_TASKS]
    if unknown or not tasks:
        raise ValueError(f"tasks {list(tasks)}: the suite's tasks are {', '.join(SUITE_TASKS)}")
    impulses = check_impulses(impulses)
    require_rliable()
    if rerun is not None:
        require_rerun()
        check_recording_path(rerun, overwrite)
    # ``out`` is held from here to the end: a second suite into it meanwhile is refused.
    with claim_out(Path(out), overwrite, SUITE_FILES) if out is not None else contextlib.nullcontext():
        check_curve(impulses)
        result, table = run_suite(
            policies, episodes, seed, num_threads, out, floor, references, curve_episodes, impulses, tasks, bodies,
            overwrite, trust, progress, executor, rerun, rerun_episodes,
        )  # fmt: skip
    if not quiet:
        print(table)
    return result


def with_references(
    policies: Sequence[str | Policy], floor: str, references: Sequence[str], trust: bool
) -> tuple[list[Policy], str, list[str]]:
    """Every policy, the floor and the references loaded too where none of ``policies`` is
    them, and the labels of the floor and the references among them (a baseline is found by
    any of its names: ``--floor trim_lqr`` scores against ``--policy lqr``)."""
    given = [p if isinstance(p, str) else p.name for p in policies]
    added: list[str] = []
    for ref in dict.fromkeys((floor, *references)):
        if find_name(ref, given + added) is None:
            added.append(ref)
    loaded = [p for _, p in load_all([*policies, *added], trust)]
    names = [p.name for p in loaded]
    found = {ref: find_name(ref, names) for ref in (floor, *references)}
    for ref, name in found.items():
        if name is None:
            raise ValueError(f"the reference {ref!r} is none of the policies {names}")
    return loaded, str(found[floor]), [str(found[r]) for r in dict.fromkeys(references)]


def ride_tasks(
    loaded: list[Policy],
    tasks: Sequence[str],
    episodes: int,
    seed: int,
    num_threads: int,
    bodies: dict[str, Any] | None,
    progress: bool,
    executor: ChunkExecutor | None,
    recording: Any,
    wall: dict[str, float],
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, np.ndarray]], dict[str, dict[str, np.ndarray]], dict]:
    """Every policy on every task: (summary, success, ridden fraction (``aggregate``'s score),
    unavailable), each task → policy → …; the wall time of each policy added to ``wall``."""
    summary: dict[str, dict[str, Any]] = {p.name: {} for p in loaded}
    success: dict[str, dict[str, np.ndarray]] = {}
    ridden: dict[str, dict[str, np.ndarray]] = {}
    unavailable: dict[str, dict[str, str]] = {}
    for task in tasks:
        success[task], ridden[task] = {}, {}
        config = task_config(task, bodies)
        limit = episode_batch(1, task, None, seed, num_threads=1, config=config).config["time_limit"]
        for policy in loaded:
            start = time.perf_counter()
            try:
                s, rows = evaluate_policy(
                    policy, task, episodes, seed, num_threads, config, None, progress,
                    executor=executor, recording=recording, label=f"{policy.name} · {task}",
                )  # fmt: skip
            except ValueError as e:
                reason = cannot_ride(policy, task, seed, config, e)
                summary[policy.name][task] = {"n/a": reason}
                unavailable.setdefault(task, {})[policy.name] = reason
                continue
            finally:
                wall[policy.name] = wall.get(policy.name, 0.0) + time.perf_counter() - start
            summary[policy.name][task] = s
            success[task][policy.name] = np.array(rows.column(success_column(task)), bool)
            time_ridden = rows.column("tracked_s" if task in SUCCESS else "length_s")
            ridden[task][policy.name] = np.minimum(np.array(time_ridden, np.float64) / limit, 1.0)
    return summary, success, ridden, unavailable


def ceilings(
    success: dict[str, dict[str, np.ndarray]],
    references: Sequence[str],
    seed: int,
    episodes: int,
    bodies: dict[str, Any] | None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Each task's survivable episodes: ridden by one of the ``references`` here, or by one of
    the shipped table's (``ceiling.shipped_survivable``, where it holds these episodes); and
    how each was found."""
    survivable, about = {}, {}
    for task, by_policy in success.items():
        here = [r for r in references if r in by_policy]
        union = np.zeros(episodes, bool)
        for r in here:
            union |= by_policy[r]
        table = shipped_survivable(task, seed, episodes, task_config(task, bodies))
        if table is not None:
            union |= table
        survivable[task] = union
        rate = float(union.mean())
        about[task] = {
            "survivable_rate": rate,
            "survivable_ci95": list(wilson(int(union.sum()), episodes)),
            "references": here,
            "shipped_table": table is not None,
        }
    return survivable, about


def run_suite(
    policies: Sequence[str | Policy],
    episodes: int,
    seed: int,
    num_threads: int,
    out: str | Path | None,
    floor: str,
    references: Sequence[str],
    curve_episodes: int | None,
    impulses: Sequence[float],
    tasks: Sequence[str],
    bodies: dict[str, Any] | None,
    overwrite: bool,
    trust: bool,
    progress: bool,
    executor: ChunkExecutor | None = None,
    rerun: str | Path | None = None,
    rerun_episodes: int = DEFAULT_EPISODES,
) -> tuple[dict[str, Any], str]:
    """``suite``'s work once its arguments are checked: (result, table)."""
    loaded, floor, references = with_references(policies, floor, references, trust)
    names = [p.name for p in loaded]
    wall: dict[str, float] = {}
    with (
        EpisodeRecording(rerun, names, range(min(rerun_episodes, episodes)), list(tasks), overwrite)
        if rerun is not None
        else contextlib.nullcontext() as recording
    ):
        summary, success, ridden, unavailable = ride_tasks(
            loaded, tasks, episodes, seed, num_threads, bodies, progress, executor, recording, wall
        )
    survivable, ceiling_about = ceilings(success, references, seed, episodes, bodies)
    curve_n = curve_episodes or episodes
    curves = {}
    for p in loaded:
        start = time.perf_counter()
        curves[p.name] = curve(p, curve_n, seed, num_threads, None, None, impulses, progress, executor)
        wall[p.name] += time.perf_counter() - start
    result = {
        "summary": summary,
        "ceiling": ceiling_about,
        "scores": scores(success, floor, survivable, unavailable=unavailable),
        "push_curve": curves,
        **statistics(by_policy(ridden)),
    }
    # The files hold what the episodes decide (the same on a cluster as here); the wall times
    # go to the settings, the run's record, and to the printed table.
    files_table = compact(result) + "\n\n" + markdown(result) + "\n\n" + aggregate_markdown(result, names)
    timed = {**result, "wall_s": {p: round(w, 1) for p, w in wall.items()}}
    table = compact(timed) + "\n\n" + markdown(timed) + "\n\n" + aggregate_markdown(result, names)
    settings = {
        "tasks": list(tasks),
        "episodes": episodes,
        "curve_episodes": curve_n,
        "seed": seed,
        "floor": floor,
        "references": list(references),
        "config": {t: task_config(t, bodies) for t in tasks},
        "impulses": list(impulses),
        "wall_s": timed["wall_s"],
        **({"ray": executor.record()} if executor is not None else {}),
    }
    if out is not None:
        where = "bodies from the whole supported range" if bodies is not None else "the default body"
        text = f"Held-out test episodes ({episode_span(seed, 0, episodes)} per task; {where}).\n\n{files_table}\n"
        files = {
            "suite.json": json_text(result), "suite.md": text, "suite_settings.json": json_text(settings),
            "profiles.png": profile_figure(result),
            "push_curve.json": json_text(curves), "push_curve.md": curve_markdown(curves) + "\n",
            "push_curve.png": figure(curves),
            "push_curve_settings.json": json_text({"episodes": curve_n, "seed": seed, "impulses": list(impulses)}),
        }  # fmt: skip
        write_files(Path(out), files, overwrite, SUITE_FILES)
    return timed, table


def by_policy(per_task: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, np.ndarray]]:
    """task → policy → x as policy → task → x (the tasks a policy has, in order)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for task, policies in per_task.items():
        for p, x in policies.items():
            out.setdefault(p, {})[task] = x
    return out


def aggregate_markdown(result: dict[str, Any], names: Sequence[str]) -> str:
    """The rliable statistics' table (``aggregate.markdown``) under its heading."""
    head = "Optimality gap and probability of improvement P(row > column), on the fraction of each episode ridden:"
    return head + "\n\n" + aggregate.markdown(result, [n for n in names if n in result["optimality_gap"]])


def parser(prog: str = "python -m unirider.evaluation suite") -> argparse.ArgumentParser:
    """The command's arguments."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy", action="append", help="as for the evaluation (repeatable; the floor and the references are added)"
    )
    ap.add_argument(
        "--episodes",
        type=int_at_least(1),
        default=DEFAULT_EPISODES_PER_TASK,
        help=f"test episodes per policy and task (>= 1; default {DEFAULT_EPISODES_PER_TASK})",
    )
    ap.add_argument(
        "--curve-episodes", type=int_at_least(1), help="episodes per impulse of the recovery curve (default --episodes)"
    )
    ap.add_argument(
        "--impulses", type=parse_impulses, default=list(IMPULSES), help="the recovery curve's impulses, N·s"
    )
    ap.add_argument("--floor", default="trim_lqr", help="the score's 0 (default trim_lqr, the trim LQR)")
    ap.add_argument(
        "--reference",
        action="append",
        help="a policy whose rides make an episode survivable, the score's 1 (repeatable; default "
        + ", ".join(SUITE_REFERENCES)
        + ", with the shipped ceiling table)",
    )
    add_stream_args(ap)
    ap.add_argument("--num-threads", type=int_at_least(1), default=2)
    ap.add_argument("--out", default="results/suite", help="output folder")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument(
        "--trust", action="store_true", help="load agent folders whose files do not match their manifest.json"
    )
    ap.add_argument(
        "--default-body", action="store_true", help="ride the default body instead of the held-out bodies (quick runs)"
    )
    ap.add_argument(
        "--task",
        action="append",
        choices=SUITE_TASKS,
        help="only this task (repeatable; default every task of the suite: quick runs score fewer tasks)",
    )
    cluster.add_ray_args(ap)
    add_rerun_args(ap)
    add_progress_arg(ap)
    return ap


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation suite") -> int:
    ap = parser(prog)
    args = ap.parse_args(argv)
    specs = args.policy or []
    if not all(map(is_baseline, specs)):
        limit_torch_threads()
    try:
        suite(
            specs,
            args.episodes,
            chosen_seed(args),
            args.num_threads,
            args.out,
            args.floor,
            tuple(args.reference) if args.reference else SUITE_REFERENCES,
            args.curve_episodes,
            args.impulses,
            tasks=tuple(args.task) if args.task else SUITE_TASKS,
            bodies=None if args.default_body else SUITE_BODIES,
            overwrite=args.overwrite,
            trust=args.trust,
            progress=args.progress,
            executor=cluster.from_args(args),
            rerun=args.rerun,
            rerun_episodes=args.rerun_episodes,
        )
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    return 0
