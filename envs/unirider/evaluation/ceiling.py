"""The suite's ceiling: which test episodes can be ridden at all.

    python -m unirider.evaluation ceiling --episodes 200 --out results/ceiling
    python -m unirider.evaluation ceiling --episodes 2 --check       # recompute a few, match the shipped table

An episode is **survivable** when a reference rides it: one of ``REFERENCES``, the baselines
and the planner under several budgets, each on the suite's held-out episodes of the task
(``suite.task_config``), an episode's success as the suite counts it (``suite.SUCCESS``:
survived; on ``track`` also followed the reference). The suite scores a policy per task by

    (success − success of the trim LQR) / (survivable − success of the trim LQR),

so a policy scores above 1 only by riding an episode that no reference rides; the suite lists
those. The references the suite rides itself (``suite.SUITE_REFERENCES``) count there on its
own episodes; the ones too slow for it (the planner's larger budgets: seconds per episode)
come from the table this command writes, ``ceiling.json``, shipped beside this module for the
suite's test stream (``SHIPPED``) and recomputed by this command.

``ceiling.json``: per task, the held-out configuration, a **fingerprint** of its test episodes
(``fingerprint``: the trim LQR's first ``FINGERPRINT_EPISODES`` episodes, state by state,
hashed: it changes when the episodes' starts, bodies, pushes, speed changes or the dynamics
change), and per reference the episodes it rides as a string of 0/1 (or why it cannot ride
the task), with their union ``survivable``. A test recomputes the fingerprints: the table must
be recomputed whenever they change. ``--check`` recomputes the first ``--episodes`` episodes
and exits 1 where any reference's episodes differ from the shipped table's.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unirider.evaluation.agents import load_policy
from unirider.evaluation.metrics import evaluate_policy
from unirider.evaluation.outputs import claim_out, json_text, write_files
from unirider.evaluation.policies import PLANNERS, Policy, canonical, ridden_config
from unirider.evaluation.push_curve import IMPULSES
from unirider.evaluation.rollouts import add_progress_arg, episode_batch, run_episodes
from unirider.evaluation.streams import add_stream_args, check_episodes, chosen_seed, int_at_least

# --- the suite's held-out test episodes ---------------------------------------------------------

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


# --- which of them can be ridden --------------------------------------------------------------------

#: Each task's success of an episode (the episode row's column): survived, and on ``track``
#: also followed the reference (``metrics.tracking_lost``).
SUCCESS = {"track": "tracked"}
#: The references: name → (baseline, configuration on top of the task's): the baselines, and
#: the named planners (``policies.PLANNERS``: plans around the nominal of each speed or the
#: orbit LQR, a longer horizon and more samples, and the clairvoyant planner, told each
#: episode's future by the environment: its rollouts apply the pushes to come and follow the
#: reference speed's changes to come, at ``mpc_long``'s budget).
REFERENCES: dict[str, tuple[str, dict[str, Any]]] = {
    "trim_lqr": ("trim_lqr", {}),
    "split_lqr": ("split_lqr", {}),
    "orbit_lqr": ("orbit_lqr", {}),
    "mpc": ("mpc", {}),
    **{name: ("mpc", settings) for name, settings in PLANNERS.items()},
}
#: The table shipped with the package (the suite's test stream, held-out bodies).
SHIPPED = Path(__file__).with_name("ceiling.json")
#: The episodes whose trajectories the fingerprint hashes.
FINGERPRINT_EPISODES = 4
#: The info entries the fingerprint hashes beside states and rewards: what decides an episode
#: (its reference speeds, its pushes, how it ended), not the readouts added for other measures.
FINGERPRINT_INFO = ("omega_ref", "push_force", "termination")
#: What ``ceiling`` writes into ``--out``.
CEILING_FILES = ("ceiling.json",)


def success_column(task: str) -> str:
    return SUCCESS.get(task, "survived")


def bits(flags: Sequence[bool]) -> str:
    return "".join("1" if f else "0" for f in flags)


def from_bits(text: str) -> np.ndarray:
    return np.array([c == "1" for c in text], bool)


def fingerprint(task: str, seed: int, config: dict[str, Any], episodes: int = FINGERPRINT_EPISODES) -> str:
    """A hash of the task's first ``episodes`` episodes of ``seed`` under ``config``, ridden by
    the trim LQR: every state and reward and the ``FINGERPRINT_INFO`` entries, rounded to 9
    significant digits (a change to the episodes or to the dynamics moves them far more; a libm's
    last bit does not)."""
    digest = hashlib.sha256()
    for ep in run_episodes(load_policy("trim_lqr"), task, episodes, seed, num_threads=1, config=config):
        info = np.column_stack([ep.col(name) for name in FINGERPRINT_INFO])
        for part in (ep.states, info, ep.rewards):
            digest.update(np.array2string(part, precision=9, floatmode="maxprec", threshold=sys.maxsize).encode())
    return digest.hexdigest()[:32]


def cannot_ride(policy: Policy, task: str, seed: int, config: dict[str, Any], error: ValueError) -> str:
    """Why ``policy`` cannot ride ``task`` (its evaluation raised ``error``): the task's batch
    builds without the policy's in-batch controller but not with it. Re-raises ``error`` for
    anything else (no controller, or a task that does not build at all)."""
    if policy.controller is None:
        raise error
    episode_batch(1, task, None, seed, num_threads=1, config=config)  # the task itself builds (else this raises)
    try:
        episode_batch(1, task, policy.controller, seed, num_threads=1, config=ridden_config(policy, config))
    except ValueError as e:
        return str(e).replace("invalid input: ", "")
    raise error


def ride(
    task: str,
    reference: str,
    episodes: int,
    seed: int,
    config: dict[str, Any],
    num_threads: int = 2,
    progress: bool = False,
    executor: Any | None = None,
) -> np.ndarray | str:
    """The episodes ``reference`` rides (success as ``SUCCESS`` counts it), or why it cannot
    ride the task at all (the task builds, but not with its controller: the orbit LQR below
    1 rad/s)."""
    baseline, extra = REFERENCES[reference]
    policy = load_policy(baseline)
    policy.name = reference
    merged = {**config, **extra}
    try:
        _, rows = evaluate_policy(
            policy,
            task,
            episodes,
            seed,
            num_threads,
            merged,
            None,
            progress,
            executor=executor,
            label=f"{reference} · {task}",
        )
    except ValueError as e:
        return cannot_ride(policy, task, seed, merged, e)
    return np.array(rows.column(success_column(task)), bool)


def compute(
    tasks: Sequence[str],
    episodes: int,
    seed: int,
    configs: dict[str, dict[str, Any]],
    references: Sequence[str] = tuple(REFERENCES),
    num_threads: int = 2,
    progress: bool = False,
    executor: Any | None = None,
) -> dict[str, Any]:
    """The table (module doc) for ``tasks`` with the held-out ``configs`` (task → config)."""
    table: dict[str, Any] = {"seed": seed, "episodes": episodes, "references": list(references), "tasks": {}}
    for task in tasks:
        config = configs[task]
        ridden: dict[str, str] = {}
        union = np.zeros(episodes, bool)
        wall: dict[str, float] = {}
        for ref in references:
            start = time.perf_counter()
            got = ride(task, ref, episodes, seed, config, num_threads, progress, executor)
            wall[ref] = round(time.perf_counter() - start, 1)
            if isinstance(got, str):
                ridden[ref] = f"n/a: {got}"
            else:
                ridden[ref] = bits(got)
                union |= got
        table["tasks"][task] = {
            "config": config,
            "fingerprint": fingerprint(task, seed, config),
            "survivable": bits(union),
            "survivable_rate": float(union.mean()),
            "ridden_by": ridden,
            "wall_s": wall,
        }
    return table


def shipped() -> dict[str, Any] | None:
    """The shipped table, or None where none is shipped."""
    return json.loads(SHIPPED.read_text()) if SHIPPED.exists() else None


def shipped_survivable(task: str, seed: int, episodes: int, config: dict[str, Any]) -> np.ndarray | None:
    """(episodes,) the shipped table's survivable episodes of ``task`` among 0 … ``episodes`` − 1
    (those past the table's own count are False: the suite's references alone decide them),
    where the table holds this ``seed`` and ``config``; else None."""
    table = shipped()
    if table is None or table["seed"] != seed:
        return None
    entry = table["tasks"].get(task)
    if entry is None or entry["config"] != json.loads(json.dumps(config)):
        return None
    out = np.zeros(episodes, bool)
    known = from_bits(entry["survivable"])[:episodes]
    out[: len(known)] = known
    return out


def differences(got: dict[str, Any], table: dict[str, Any]) -> list[str]:
    """Where ``got`` (a table of the first episodes) disagrees with ``table``."""
    out = []
    if got["seed"] != table["seed"]:
        return [f"seed {got['seed']} is not the table's {table['seed']}"]
    if got["episodes"] > table["episodes"]:
        return [f"the table holds {table['episodes']} episodes per task, not {got['episodes']}: check fewer"]
    for task, entry in got["tasks"].items():
        theirs = table["tasks"].get(task)
        if theirs is None:
            out.append(f"{task}: not in the table")
            continue
        if entry["config"] != theirs["config"]:
            out.append(f"{task}: configuration {entry['config']} is not the table's {theirs['config']}")
        if entry["fingerprint"] != theirs["fingerprint"]:
            out.append(
                f"{task}: the test episodes changed (fingerprint {entry['fingerprint']} ≠ {theirs['fingerprint']})"
            )
        n = got["episodes"]
        for ref, mine in entry["ridden_by"].items():
            if ref not in theirs["ridden_by"]:
                out.append(f"{task}: {ref} not in the table")
                continue
            expected = theirs["ridden_by"][ref]
            expected = expected if expected.startswith("n/a") else expected[:n]
            if (mine.startswith("n/a")) != (expected.startswith("n/a")) or (
                not mine.startswith("n/a") and mine != expected
            ):
                out.append(f"{task}: {ref} rides {mine}, the table says {expected}")
    return out


def markdown(table: dict[str, Any]) -> str:
    refs = table["references"]
    lines = [
        "| task | survivable [episodes] | " + " | ".join(refs) + " |",
        "|" + "---|" * (len(refs) + 2),
    ]
    for task, entry in table["tasks"].items():
        cells = []
        for ref in refs:
            r = entry["ridden_by"][ref]
            cells.append("n/a" if r.startswith("n/a") else f"{100 * from_bits(r).mean():.0f} %")
        n = len(entry["survivable"])
        lines.append(f"| {task} | {100 * entry['survivable_rate']:.0f} % [{n}] | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parser(prog: str = "python -m unirider.evaluation ceiling") -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int_at_least(1), default=200, help="test episodes per task (>= 1)")
    ap.add_argument("--task", action="append", choices=SUITE_TASKS, help="only this task (repeatable; default all)")
    ap.add_argument(
        "--reference",
        action="append",
        type=canonical,
        choices=list(REFERENCES),
        help="only this reference (repeatable; default all; a baseline's older name is read as its own)",
    )
    ap.add_argument("--default-body", action="store_true", help="the default body instead of the held-out bodies")
    add_stream_args(ap)
    ap.add_argument("--num-threads", type=int_at_least(1), default=2)
    ap.add_argument("--out", default="results/ceiling", help="output folder")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument(
        "--check",
        action="store_true",
        help="compare with the shipped table instead of writing one (exit 1 on a difference)",
    )
    add_progress_arg(ap)
    return ap


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation ceiling") -> int:
    args = parser(prog).parse_args(argv)
    tasks = tuple(args.task) if args.task else SUITE_TASKS
    references = tuple(args.reference) if args.reference else tuple(REFERENCES)
    seed = chosen_seed(args)
    bodies = None if args.default_body else SUITE_BODIES
    configs = {t: task_config(t, bodies) for t in tasks}
    try:
        check_episodes(seed, 0, args.episodes)
        held = contextlib.nullcontext() if args.check else claim_out(Path(args.out), args.overwrite, CEILING_FILES)
        with held:
            table = compute(tasks, args.episodes, seed, configs, references, args.num_threads, args.progress)
            if not args.check:
                write_files(Path(args.out), {"ceiling.json": json_text(table)}, args.overwrite, CEILING_FILES)
    except (ValueError, OSError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    print(markdown(table))
    if args.check:
        theirs = shipped()
        if theirs is None:
            print(f"{prog}: error: no shipped table at {SHIPPED}", file=sys.stderr)
            return 2
        found = differences(table, theirs)
        for line in found:
            print(line, file=sys.stderr)
        print("matches the shipped table" if not found else f"{len(found)} differences from the shipped table")
        return 1 if found else 0
    return 0
