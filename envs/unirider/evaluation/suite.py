"""The suite: every task's test episodes for every policy, one table and one score.

    python -m unirider.evaluation suite --policy trim_lqr --policy mpc --policy runs/ppo/best_model.zip \\
        --episodes 50 --out results/suite

Each policy rides the same held-out test episodes of each task of ``SUITE_TASKS`` and the
recovery curve (``unirider.evaluation.push_curve``). The table gives per task: survival with
its Wilson 95 % interval, the speed RMSE (``track``: also within 2 s of each change of the
reference, ``change_speed_rmse``), the torque-step RMS (the RMS change of the applied torque
from one control step to the next, mean of the three actuators), MBP/CP crossings per second;
per policy the push tolerance; and the **normalized score** per task,

    (survival − survival of the floor) / (survival of the ceiling − survival of the floor),

the trim LQR the floor (``--floor trim_lqr``) and the planner the measured ceiling
(``--ceiling mpc``; each found among the policies by any of its names, ``lqr`` too), with a
percentile bootstrap interval over the episodes (resampled together for every policy: they are
the same riders), and its interquartile mean over the tasks (IQM, rliable's
aggregate, with the interval of the same resamples). A task where floor and ceiling survive
alike scores NaN (nothing to normalize by) and is left out of the IQM.

**A policy that cannot ride a task** is reported "n/a" there with the reason, never a 0: the
orbit LQR (``orbit_lqr``) has orbits for wheel speeds of 1–100 rad/s only, so it cannot stand
still (``balance``) or follow ``track`` down to 0 m/s. It is n/a exactly where the task's batch
cannot be built with the policy's in-batch controller but can without it (``cannot_ride``); any
other error still stops the suite. An n/a task has no score for that policy and is left out of
its IQM (the IQM's tasks are listed beside it); where the floor or the ceiling is n/a, the task
has no score for anyone.

**The held-out test stream.** The suite's episodes are not the tasks' defaults: every episode
draws its rider's body from the whole supported range (``SUITE_BODIES``: heights 1.15–2.10 m,
masses 20–150 kg, on a 6 × 6 grid), which no shipped training recipe uses (they train the
default body; ``cruise`` keeps the default body, ``DEFAULT_BODY_TASKS``), and ``push`` draws
impulses from the whole range of the recovery curve (0–40 N·s, where the training default is
0–20). The score so measures generalization, as the randomized
second phase of the musculoskeletal challenges does. The episodes are those of ``--stream
test`` (the default) or ``--seed``.

Writes ``suite.json`` (policy → task → summary, scores, tolerance), ``suite.md`` (the table,
also printed), ``suite_settings.json``, and the recovery curve's files, together under the
rule of every ``--out`` (``unirider.evaluation.outputs``).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unirider.evaluation import cluster
from unirider.evaluation.agents import limit_torch_threads, load_all
from unirider.evaluation.metrics import evaluate_policy
from unirider.evaluation.outputs import claim_out, json_text, write_files
from unirider.evaluation.policies import Policy, find_name, is_baseline, same_baseline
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
from unirider.evaluation.stats import BOOTSTRAP_SEED, iqm, percentile_interval, resample_counts
from unirider.evaluation.streams import (
    TEST_SEED,
    add_stream_args,
    check_episodes,
    chosen_seed,
    episode_span,
    int_at_least,
)
from unirider.evaluation.tables import interval_text

#: The suite's tasks, in the table's order.
SUITE_TASKS = ("balance", "ride", "push", "track", "cruise")
#: The tasks ridden on the default body: cruise starts on each body's and speed's orbit, and
#: the small riders of the range have none at the faster cadences (1.15 m, 20 kg: none at 4.5 m/s).
DEFAULT_BODY_TASKS = frozenset({"cruise"})
#: The held-out bodies: the whole supported range (``unirider`` body limits) on a 6 × 6 grid.
SUITE_BODIES = {"height": [1.15, 2.10], "mass": [20.0, 150.0], "height_step": 0.19, "mass_step": 26.0}
#: Each task's held-out overrides on top of its preset, besides the bodies.
SUITE_CONFIG: dict[str, dict[str, Any]] = {"push": {"push_impulse_min": 0.0, "push_impulse_max": max(IMPULSES)}}


def task_config(task: str, bodies: dict[str, Any] | None = SUITE_BODIES) -> dict[str, Any]:
    """The held-out test overrides of ``task``: ``SUITE_CONFIG`` and the bodies (None: the
    default body, for quick runs; building the 36 bodies' trims and controllers takes ~20 s)."""
    held_out = bodies is not None and task not in DEFAULT_BODY_TASKS
    return {**SUITE_CONFIG.get(task, {}), **({"bodies": bodies} if held_out else {})}


#: Bootstrap resamples of the scores.
SCORE_RESAMPLES = 2000
#: What ``suite`` writes into ``--out``.
SUITE_FILES = ("suite.json", "suite.md", "suite_settings.json", *CURVE_FILES)


def torque_step_rms(summary: dict[str, Any]) -> float:
    """The mean over the three actuators of the RMS step-to-step change of the applied torque."""
    return float(np.mean([summary[f"rate_rms_{n}"] for n in ("tau_b", "tau_tL", "tau_tR")]))


def cannot_ride(policy: Policy, task: str, seed: int, config: dict[str, Any], error: ValueError) -> str:
    """Why ``policy`` cannot ride ``task`` (its evaluation raised ``error``): the task's batch
    builds without the policy's in-batch controller but not with it. Re-raises ``error`` for
    anything else (no controller, or a task that does not build at all)."""
    if policy.controller is None:
        raise error
    episode_batch(1, task, None, seed, num_threads=1, config=config)  # the task itself builds (else this raises)
    try:
        episode_batch(1, task, policy.controller, seed, num_threads=1, config=config)
    except ValueError as e:
        return str(e).replace("invalid input: ", "")
    raise error


def scores(
    survived: dict[str, dict[str, np.ndarray]],
    floor: str,
    ceiling: str,
    resamples: int = SCORE_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    unavailable: dict[str, dict[str, str]] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per task of ``survived`` (task → policy → (episodes,) bools): each policy's normalized
    score with its bootstrap interval, the episodes resampled together for all policies; and
    per policy the IQM over tasks on the same resamples. NaN where floor and ceiling agree.
    ``unavailable`` (task → policy → reason): the policies that cannot ride a task, absent from
    its ``survived``; their score there is NaN with ``"n/a"`` the reason, and so is everyone's
    where the floor or the ceiling is among them."""
    unavailable = unavailable or {}
    per_task: dict[str, dict[str, Any]] = {}
    reps: dict[str, list[np.ndarray]] = {}
    for i, (task, by_policy) in enumerate(survived.items()):
        missing = unavailable.get(task, {})
        per_task[task] = {}
        refs = [r for r in (floor, ceiling) if r in missing]
        if refs:
            for p in [*by_policy, *missing]:
                reason = missing.get(p, f"{refs[0]} (the score's {'floor' if refs[0] == floor else 'ceiling'}) is n/a")
                per_task[task][p] = {"score": math.nan, "score_ci95": [math.nan, math.nan], "n/a": reason}
                reps.setdefault(p, []).append(np.full(resamples, np.nan))
            continue
        n = len(by_policy[floor])
        rng = np.random.default_rng(seed + i)
        w = np.concatenate(list(resample_counts(n, resamples, rng)))  # (resamples, n) counts
        rate = {p: s.astype(np.float64) for p, s in by_policy.items()}
        lo, hi = rate[floor].mean(), rate[ceiling].mean()
        lo_r, hi_r = w @ rate[floor] / n, w @ rate[ceiling] / n
        for p, reason in missing.items():
            per_task[task][p] = {"score": math.nan, "score_ci95": [math.nan, math.nan], "n/a": reason}
            reps.setdefault(p, []).append(np.full(resamples, np.nan))
        for p, r in rate.items():
            with np.errstate(invalid="ignore", divide="ignore"):
                point = (r.mean() - lo) / (hi - lo) if hi != lo else math.nan
                rep = np.where(hi_r != lo_r, (w @ r / n - lo_r) / (hi_r - lo_r), np.nan)
            finite = rep[np.isfinite(rep)]
            ci = percentile_interval(finite).tolist() if len(finite) and not math.isnan(point) else [math.nan, math.nan]
            per_task[task][p] = {"score": float(point), "score_ci95": ci}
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


def markdown(result: dict[str, Any]) -> str:
    """One row per policy and task, then one per policy with its tolerance and IQM."""
    head = (
        "| policy | task | survival [95 % CI] | speed RMSE (m/s) | after a change (m/s) | torque-step RMS (N·m) "
        "| crossings/s | normalized score [95 % CI] |\n|" + "---|" * 8
    )
    lines = [head]
    for name, tasks in result["summary"].items():
        for task, s in tasks.items():
            if "n/a" in s:
                lines.append(f"| {name} | {task} | n/a: {s['n/a']} | – | – | – | – | n/a |")
                continue
            survival = interval_text(s["survival_rate"], s.get("survival_ci95"), 0, 100, " %")
            change = f"{s['change_speed_rmse']:.3f}" if "change_speed_rmse" in s else "–"
            lines.append(
                f"| {name} | {task} | {survival} | {s['speed_rmse']:.3f} | {change} | {torque_step_rms(s):.2f} "
                f"| {s['crossings_per_s']:.2f} | {_score_text(result['scores']['tasks'][task][name])} |"
            )
    lines += ["", "| policy | push tolerance | IQM of the normalized scores [95 % CI] (tasks) |", "|---|---|---|"]
    for name in result["summary"]:
        a = result["scores"]["iqm"][name]
        iqm_text = "–" if math.isnan(a["iqm"]) else f"{a['iqm']:.2f} [{a['iqm_ci95'][0]:.2f}, {a['iqm_ci95'][1]:.2f}]"
        tolerance = tolerance_text(result["push_curve"][name]["tolerance"])
        lines.append(f"| {name} | {tolerance} | {iqm_text} ({', '.join(a['tasks'])}) |")
    return "\n".join(lines)


def compact(result: dict[str, Any]) -> str:
    """The headline: one row per policy, its survival per task, push tolerance and IQM."""
    tasks = list(next(iter(result["summary"].values())))
    lines = [
        "| policy | " + " | ".join(tasks) + " | push tolerance | IQM of the scores [95 % CI] |",
        "|" + "---|" * (len(tasks) + 3),
    ]
    for name, by_task in result["summary"].items():
        cells = [
            "n/a" if "n/a" in s else interval_text(s["survival_rate"], s.get("survival_ci95"), 0, 100, " %")
            for s in by_task.values()
        ]
        a = result["scores"]["iqm"][name]
        iqm_text = "–" if math.isnan(a["iqm"]) else f"{a['iqm']:.2f} [{a['iqm_ci95'][0]:.2f}, {a['iqm_ci95'][1]:.2f}]"
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {tolerance_text(result['push_curve'][name]['tolerance'])} | {iqm_text} |"
        )
    return "\n".join(lines)


def suite(
    policies: Sequence[str | Policy],
    episodes: int = 50,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    out: str | Path | None = None,
    floor: str = "trim_lqr",
    ceiling: str = "mpc",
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
    """Runs the suite; the floor and the ceiling are evaluated too where not among ``policies``;
    ``executor``: run the chunks there (``cluster.RayExecutor``), recorded in the settings;
    ``rerun``: also write the first ``rerun_episodes`` episodes of every policy and task into
    that Rerun recording (``unirider.evaluation.recording``)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    check_episodes(seed, 0, episodes)
    if floor == ceiling or same_baseline(floor, ceiling):
        raise ValueError(f"--floor and --ceiling are both {floor!r}: the score needs two references")
    unknown = [t for t in tasks if t not in SUITE_TASKS]
    if unknown or not tasks:
        raise ValueError(f"tasks {list(tasks)}: the suite's tasks are {', '.join(SUITE_TASKS)}")
    impulses = check_impulses(impulses)
    if rerun is not None:
        require_rerun()
        check_recording_path(rerun, overwrite)
    # ``out`` is held from here to the end: a second suite into it meanwhile is refused.
    with claim_out(Path(out), overwrite, SUITE_FILES) if out is not None else contextlib.nullcontext():
        check_curve(impulses)
        result, table = run_suite(
            policies, episodes, seed, num_threads, out, floor, ceiling, curve_episodes, impulses, tasks, bodies,
            overwrite, trust, progress, executor, rerun, rerun_episodes,
        )  # fmt: skip
    if not quiet:
        print(table)
    return result


def run_suite(
    policies: Sequence[str | Policy],
    episodes: int,
    seed: int,
    num_threads: int,
    out: str | Path | None,
    floor: str,
    ceiling: str,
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
    loaded, floor, ceiling = with_references(policies, floor, ceiling, trust)
    names = [p.name for _, p in loaded]
    with (
        EpisodeRecording(rerun, names, range(min(rerun_episodes, episodes)), list(tasks), overwrite)
        if rerun is not None
        else contextlib.nullcontext() as recording
    ):
        summary, survived, unavailable = ride_tasks(
            loaded, tasks, bodies, episodes, seed, num_threads, progress, executor, recording
        )
    curve_n = curve_episodes or episodes
    curves = {p.name: curve(p, curve_n, seed, num_threads, None, None, impulses, progress, executor) for _, p in loaded}
    result = {
        "summary": summary,
        "scores": scores(survived, floor, ceiling, unavailable=unavailable),
        "push_curve": curves,
    }
    table = compact(result) + "\n\n" + markdown(result)
    settings = {
        "tasks": list(tasks),
        "episodes": episodes,
        "curve_episodes": curve_n,
        "seed": seed,
        "floor": floor,
        "ceiling": ceiling,
        "config": {t: task_config(t, bodies) for t in tasks},
        "impulses": list(impulses),
        **({"ray": executor.record()} if executor is not None else {}),
    }
    if out is not None:
        where = "bodies from the whole supported range" if bodies is not None else "the default body"
        text = f"Held-out test episodes ({episode_span(seed, 0, episodes)} per task; {where}).\n\n{table}\n"
        files = {
            "suite.json": json_text(result), "suite.md": text, "suite_settings.json": json_text(settings),
            "push_curve.json": json_text(curves), "push_curve.md": curve_markdown(curves) + "\n",
            "push_curve.png": figure(curves),
            "push_curve_settings.json": json_text({"episodes": curve_n, "seed": seed, "impulses": list(impulses)}),
        }  # fmt: skip
        write_files(Path(out), files, overwrite, SUITE_FILES)
    return result, table


def with_references(
    policies: Sequence[str | Policy], floor: str, ceiling: str, trust: bool
) -> tuple[list[tuple[str, Policy]], str, str]:
    """(source, policy) of every policy, the floor and the ceiling loaded too where none of
    ``policies`` is them, and the names of the floor and the ceiling among them (a baseline is
    found by any of its names: ``--floor trim_lqr`` scores against ``--policy lqr``)."""
    given = [p if isinstance(p, str) else p.name for p in policies]
    loaded = load_all([*policies, *(r for r in (floor, ceiling) if find_name(r, given) is None)], trust)
    names = [p.name for _, p in loaded]
    found = [find_name(ref, names) for ref in (floor, ceiling)]
    for ref, name in zip((floor, ceiling), found, strict=True):
        if name is None:
            raise ValueError(f"the reference {ref!r} is none of the policies {names}")
    return loaded, found[0], found[1]


def ride_tasks(
    loaded: Sequence[tuple[str, Policy]],
    tasks: Sequence[str],
    bodies: dict[str, Any] | None,
    episodes: int,
    seed: int,
    num_threads: int,
    progress: bool,
    executor: ChunkExecutor | None,
    recording: EpisodeRecording | None,
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, np.ndarray]], dict[str, dict[str, str]]]:
    """Every policy on every task's held-out episodes: (policy → task → summary, task → policy
    → survived per episode, task → policy → why it cannot ride that task)."""
    summary: dict[str, dict[str, Any]] = {p.name: {} for _, p in loaded}
    survived: dict[str, dict[str, np.ndarray]] = {}
    unavailable: dict[str, dict[str, str]] = {}
    for task in tasks:
        survived[task] = {}
        config = task_config(task, bodies)
        for _, policy in loaded:
            try:
                s, rows = evaluate_policy(
                    policy, task, episodes, seed, num_threads, config, None, progress,
                    executor=executor, recording=recording,
                )  # fmt: skip
            except ValueError as e:
                reason = cannot_ride(policy, task, seed, config, e)
                summary[policy.name][task] = {"n/a": reason}
                unavailable.setdefault(task, {})[policy.name] = reason
                continue
            summary[policy.name][task] = s
            survived[task][policy.name] = np.array(rows.column("survived"), bool)
    return summary, survived, unavailable


def parser(prog: str = "python -m unirider.evaluation suite") -> argparse.ArgumentParser:
    """The command's arguments."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy", action="append", help="as for the evaluation (repeatable; the floor and ceiling are added)"
    )
    ap.add_argument("--episodes", type=int_at_least(1), default=50, help="test episodes per policy and task (>= 1)")
    ap.add_argument(
        "--curve-episodes", type=int_at_least(1), help="episodes per impulse of the recovery curve (default --episodes)"
    )
    ap.add_argument(
        "--impulses", type=parse_impulses, default=list(IMPULSES), help="the recovery curve's impulses, N·s"
    )
    ap.add_argument("--floor", default="trim_lqr", help="the score's 0 (default trim_lqr, the trim LQR)")
    ap.add_argument("--ceiling", default="mpc", help="the score's 1 (default mpc, the planner)")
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
            args.ceiling,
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
