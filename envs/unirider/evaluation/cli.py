"""Headless evaluation on fixed seeds: the same episodes for every policy.

    python -m unirider.evaluation --policy trim_lqr --policy split_lqr --policy runs/ppo/model.zip \\
        --task ride --episodes 100 --num-threads 2 --out results/ --against trim_lqr
    python -m unirider.evaluation --policy trim_lqr --policy runs/ppo/model.zip --first-episode 17 --episodes 1

The episodes are those of the *test* stream by default (``--stream test``; ``--stream
validation`` gives the training callback's, ``--seed`` any other seed; see
``unirider.evaluation.streams``): episodes ``--first-episode`` K … K + N − 1 for ``--episodes`` N, episode i
being rider i, so a single hard episode can be re-run alone by every policy.

Writes ``summary.json`` (policy name → metrics, each rate and mean with its 95 % interval
``<key>_ci95``, see ``unirider.evaluation.metrics``), ``episodes_<policy>.csv`` (one row per episode,
identified by seed and episode index), ``summary.md`` (the Markdown table, also printed),
``evaluation.json`` (the settings) and, with ``--against NAME``, ``comparison.json`` and
``comparison.md``: every policy paired against NAME on these episodes (``unirider.evaluation.compare``).
The episodes run in chunks of riders (``unirider.evaluation.rollouts.episode_chunks``): each chunk's rows go to
its CSV as the chunk ends, the summary is made from the rows' per-episode numbers, and memory
does not grow with the number of episodes. Every file is written into a temporary folder
beside ``--out`` (the CSVs as the episodes end, the rest once every policy is evaluated) and
moved into ``--out`` together at the end, so a failed or interrupted run leaves an earlier
evaluation untouched. A
folder that already holds an evaluation is refused unless ``--overwrite`` is given, which
replaces those files (and removes that evaluation's other CSVs); other files in ``--out`` (the
main job's ``agent/``, ``figures/`` …) are left alone.

Policies: ``trim_lqr`` (trim-scheduled LQR with push-only allocation, spec §8.2),
``split_lqr`` (the paper's split LQR, §8.1), ``mpc`` (the planner), ``orbit_lqr`` (the LQR
around the periodic orbit), ``zero`` (no torque), ``agent:NAME`` (a shipped agent), the
``.zip`` of an agent saved by a training run (its residual controller and observation
normalisation are read from the files next to it), or an RLlib run folder. The older names
``lqr``, ``split-lqr`` and ``orbit-lqr`` are accepted too, and a policy given by one keeps it
as its name in the files (``unirider.evaluation.policies``). An agent folder is code (its files hold pickles): it
is loaded only if its files match the ``manifest.json`` its training wrote, or with ``--trust``
(``unirider.evaluation.agents``).

With ``--ray ADDRESS`` the chunks run as tasks on the nodes of a Ray cluster
(``unirider.evaluation.cluster``): the same files, and ``evaluation.json`` names the node that
ran each chunk.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import unirider
from unirider.evaluation import ceiling, cluster, datasets, push_curve, suite
from unirider.evaluation.agents import limit_torch_threads, load_all
from unirider.evaluation.compare import COMPARISON_FILES, compare, comparison_files, from_rows, markdown
from unirider.evaluation.metrics import EpisodeRows, evaluate_policy
from unirider.evaluation.outputs import claim_out, json_text, safe_name, staged_files, write_into
from unirider.evaluation.policies import BASELINES, PLANNERS, Policy, find_name, is_baseline, ridden_config
from unirider.evaluation.recording import (
    DEFAULT_EPISODES,
    EpisodeRecording,
    add_rerun_args,
    check_recording_path,
    require_rerun,
)
from unirider.evaluation.rollouts import ChunkExecutor, add_progress_arg, check_config, parse_json
from unirider.evaluation.streams import (
    TEST_SEED,
    add_stream_args,
    check_episodes,
    chosen_seed,
    episode_span,
    int_at_least,
    stream_name,
)
from unirider.evaluation.tables import markdown_table

#: What ``evaluate`` writes into ``--out`` (and replaces there with ``overwrite``; a comparison
#: of an earlier evaluation goes with it).
RESULT_FILES = ("summary.json", "evaluation.json", "summary.md", *COMPARISON_FILES, "episodes_*.csv")
#: The policies of an evaluation that names none.
DEFAULT_POLICIES = ("trim_lqr", "split_lqr")


def episodes_text(meta: dict[str, Any]) -> str:
    """``100 episodes (0–99) of the test stream (seed …)``, from an evaluation's settings."""
    return episode_span(meta["seed"], meta.get("first_episode", 0), meta["episodes"])


def csv_name(policy: str) -> str:
    """The file of a policy's episode rows."""
    return f"episodes_{safe_name(policy)}.csv"


def result_files(
    summary: dict[str, dict[str, Any]],
    meta: dict[str, Any],
    table: str,
    comparison: dict[str, Any] | None = None,
) -> dict[str, str]:
    """The evaluation's files but the episode CSVs (``evaluate_policy`` streams those): name → text."""
    files = {"summary.json": json_text(summary)}
    files["evaluation.json"] = json_text(meta)
    files["summary.md"] = (
        f"Task `{meta['task']}`, {episodes_text(meta)}: episode i is rider i reset with seed + i. "
        "Survival with its Wilson 95 % interval, mean length with a bootstrap 95 % interval over the episodes."
        f"\n\n{table}\n"
    )
    if comparison is not None:
        files.update(comparison_files(comparison))
    return files


def check_against(against: str, names: Sequence[str]) -> str:
    """The evaluated policy that ``against`` names (``policies.find_name``: ``trim_lqr`` finds
    ``lqr``); refuses one that is none of them, or that is alone."""
    found = find_name(against, names)
    if found is None:
        raise ValueError(f"--against {against}: no such policy among {', '.join(names)} (add --policy {against})")
    if len(names) < 2:
        raise ValueError(f"--against {against}: nothing to compare it with (add another --policy)")
    return found


def evaluate(
    policies: Sequence[str | Policy],
    task: str = "ride",
    episodes: int = 100,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    out: str | Path | None = "results",
    config: dict | None = None,
    params: dict | None = None,
    progress: bool = True,
    quiet: bool = False,
    overwrite: bool = False,
    trust: bool = False,
    first: int = 0,
    against: str | None = None,
    executor: ChunkExecutor | None = None,
    rerun: str | Path | None = None,
    rerun_episodes: int = DEFAULT_EPISODES,
) -> dict[str, dict[str, Any]]:
    """Evaluates every policy on episodes ``first … first + episodes − 1`` of ``seed``; then
    writes the files under ``out`` (if given) together. ``overwrite``: replace an earlier
    evaluation in ``out``; ``trust``: load agents whose folder does not match its manifest (see
    ``load_agent``); ``against``: also pair every policy against the one of that name
    (``comparison.json``); ``executor``: run the chunks there (``cluster.RayExecutor``: a Ray
    cluster), the nodes that ran them recorded in ``evaluation.json``; ``rerun``: also write the
    first ``rerun_episodes`` episodes of every policy into that Rerun recording
    (``unirider.evaluation.recording``)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    check_episodes(seed, first, episodes)
    if rerun is not None:
        require_rerun()
        check_recording_path(rerun, overwrite)
    # ``out`` is held from here to the end: a second evaluation into it meanwhile is refused.
    with claim_out(Path(out), overwrite, RESULT_FILES) if out is not None else contextlib.nullcontext():
        loaded = load_all(policies, trust)
        if against is not None:
            against = check_against(against, [p.name for _, p in loaded])
        for _, policy in loaded:  # every policy's batch builds before any episode runs
            check_config(task, ridden_config(policy, config), params, policy.controller)
        recorded = range(first, first + min(rerun_episodes, episodes))
        names = [p.name for _, p in loaded]
        with (
            EpisodeRecording(rerun, names, recorded, [task], overwrite)
            if rerun is not None
            else contextlib.nullcontext()
        ) as recording:
            summary, table, meta, comparison = evaluate_loaded(
                loaded,
                task,
                episodes,
                seed,
                num_threads,
                out,
                config,
                params,
                progress,
                overwrite,
                first,
                against,
                executor,
                recording,
            )
    if not quiet:
        print(f"\nTask {task}, {episodes_text(meta)}\n")
        print(table)
        if comparison is not None:
            print("\n" + markdown(comparison))
    return summary


def evaluate_loaded(
    loaded: Sequence[tuple[str, Policy]],
    task: str,
    episodes: int,
    seed: int,
    num_threads: int,
    out: str | Path | None,
    config: dict | None,
    params: dict | None,
    progress: bool,
    overwrite: bool,
    first: int,
    against: str | None,
    executor: ChunkExecutor | None = None,
    recording: EpisodeRecording | None = None,
) -> tuple[dict[str, dict[str, Any]], str, dict[str, Any], dict[str, Any] | None]:
    """``evaluate``'s work on its loaded policies: (summary, table, settings, comparison)."""
    summary: dict[str, dict[str, Any]] = {}
    rows: dict[str, EpisodeRows] = {}
    # The CSVs go into the staging folder as the episodes end, the rest once every policy is
    # evaluated; the folder moves into ``out`` only when all of it is written.
    with staged_files(Path(out), overwrite, RESULT_FILES) if out is not None else contextlib.nullcontext() as stage:
        for source, policy in loaded:
            t0 = time.perf_counter()
            csv_path = None if stage is None else stage / csv_name(policy.name)
            s, rows[policy.name] = evaluate_policy(
                policy,
                task,
                episodes,
                seed,
                num_threads,
                config,
                params,
                progress,
                first,
                csv_path,
                executor,
                recording,
            )
            s["wall_s"] = time.perf_counter() - t0
            s["source"] = source
            if policy.config:  # the settings it rode with whatever --config said (its actuator)
                s["own_config"] = dict(policy.config)
            if policy.meta:
                s["trained"] = {
                    k: policy.meta.get(k) for k in ("algo", "residual", "timesteps", "seed", "wall_s", "normalizer")
                }
            summary[policy.name] = s
        table = markdown_table(summary)
        meta = {
            "task": task,
            "episodes": episodes,
            "first_episode": first,
            "seed": seed,
            "stream": stream_name(seed),
            "config": config or {},
            "params": params or {},
            **({"ray": executor.record()} if executor is not None else {}),
        }
        comparison = None
        if against is not None:
            comparison = compare([from_rows(name, summary[name], r, meta) for name, r in rows.items()], against)
        if stage is not None:
            write_into(stage, result_files(summary, meta, table, comparison))
    return summary, table, meta, comparison


#: ``unirider-evaluate NAME …`` (``python -m unirider.evaluation NAME …``) → the command's main;
#: without a name, the evaluation itself (``evaluation_main``). One table for both forms.
SUBCOMMANDS: dict[str, Callable[..., int]] = {
    "suite": suite.main,
    "ceiling": ceiling.main,
    "push-curve": push_curve.main,
    "dataset": datasets.main,
}
#: The module behind each subcommand (its doc's first line is its line in ``--help``).
SUBCOMMAND_MODULES = {"suite": suite, "ceiling": ceiling, "push-curve": push_curve, "dataset": datasets}


def default_prog() -> str:
    """How the command was called: ``unirider-evaluate`` (the console script) or ``python -m
    unirider.evaluation``."""
    return "unirider-evaluate" if Path(sys.argv[0]).name == "unirider-evaluate" else "python -m unirider.evaluation"


def subcommands_text(prog: str) -> str:
    """The subcommands' lines of ``--help``."""
    width = max(map(len, SUBCOMMANDS))
    lines = [
        f"  {name:<{width}}  {(SUBCOMMAND_MODULES[name].__doc__ or '').strip().splitlines()[0]}" for name in SUBCOMMANDS
    ]
    return "subcommands (" + prog + " NAME --help for each):\n" + "\n".join(lines)


def parser(prog: str = "python -m unirider.evaluation") -> argparse.ArgumentParser:
    """The evaluation's arguments (without a subcommand)."""
    ap = argparse.ArgumentParser(
        prog=prog,
        usage=f"%(prog)s [{' | '.join(SUBCOMMANDS)}] [options]",
        description=__doc__.split("\n\n")[0],
        epilog=subcommands_text(prog),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--policy",
        action="append",
        help=f"{', '.join(BASELINES)}, a named planner ({', '.join(PLANNERS)}), agent:NAME (shipped: "
        f"unirider.agents.list()), PATH.zip (SB3) or an RLlib run folder (repeatable; default: "
        f"{' and '.join(DEFAULT_POLICIES)})",
    )
    ap.add_argument("--task", default="ride", choices=unirider.TASKS)
    ap.add_argument("--episodes", type=int_at_least(1), default=100, help="episodes per policy (>= 1)")
    ap.add_argument(
        "--first-episode",
        type=int_at_least(0),
        default=0,
        metavar="K",
        help="evaluate episodes K … K + episodes − 1 (default 0)",
    )
    add_stream_args(ap)
    ap.add_argument("--num-threads", type=int_at_least(1), default=2, help="threads stepping the batch")
    ap.add_argument("--out", default="results", help="output folder")
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier evaluation in --out")
    ap.add_argument(
        "--against", metavar="NAME", help="pair every policy against this one, e.g. trim_lqr (writes comparison.json)"
    )
    ap.add_argument(
        "--trust",
        action="store_true",
        help="load agent folders whose files do not match their manifest.json (their pickles run code)",
    )
    ap.add_argument("--config", type=parse_json, help="environment overrides (JSON object or file)")
    ap.add_argument("--params", type=parse_json, help="model parameter overrides (JSON object or file)")
    cluster.add_ray_args(ap)
    add_rerun_args(ap)
    add_progress_arg(ap)
    return ap


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """``unirider-evaluate [NAME] …``: the subcommand ``NAME`` (``SUBCOMMANDS``) or, without
    one, the evaluation."""
    argv = sys.argv[1:] if argv is None else list(argv)
    prog = prog or default_prog()
    if argv[:1] and argv[0] in SUBCOMMANDS:
        return SUBCOMMANDS[argv[0]](argv[1:], f"{prog} {argv[0]}")
    return evaluation_main(argv, prog)


def evaluation_main(argv: Sequence[str], prog: str = "python -m unirider.evaluation") -> int:
    """The evaluation's command line (``main`` without a subcommand)."""
    args = parser(prog).parse_args(argv)
    specs = args.policy or list(DEFAULT_POLICIES)
    if not all(map(is_baseline, specs)):  # the baselines need no torch (importing it takes ~0.7 GB)
        limit_torch_threads()
    try:
        evaluate(
            specs,
            args.task,
            args.episodes,
            chosen_seed(args),
            args.num_threads,
            args.out,
            args.config,
            args.params,
            progress=args.progress,
            overwrite=args.overwrite,
            trust=args.trust,
            first=args.first_episode,
            against=args.against,
            executor=cluster.from_args(args),
            rerun=args.rerun,
            rerun_episodes=args.rerun_episodes,
        )
    except (ValueError, OSError, ImportError) as e:  # bad paths, parameters, configurations; untrusted agents
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
