"""Paired comparison of policies evaluated on the same episodes, and the aggregate over the
training seeds of one method.

    python -m unirider.evaluation.compare results/ --against trim_lqr
    python -m unirider.evaluation.compare results/base results/ppo-s0 results/ppo-s1 results/ppo-s2 \\
        --against trim_lqr --group "residual PPO=ppo-s0,ppo-s1,ppo-s2" --out results/

Each input is an evaluation folder of ``unirider.evaluation`` (or its ``summary.json``): the
episode rows come from its ``episodes_<policy>.csv``, identified by (seed, episode index). For
every policy against the reference (``--against``; a baseline is found by any of its names,
``--against trim_lqr`` pairs against an evaluation's ``lqr``): both survival rates with their Wilson
interval, the survival difference with Newcombe's paired interval, the discordant pairs and
the exact McNemar p-value (methods: ``unirider.evaluation.stats``). For every ``--group NAME=MEMBER,…``
(a member is a policy name, an input folder or an agent's run folder; ``--group-seeds`` groups
the agents whose names differ only in a trailing ``-s<seed>``): the interquartile mean over its
runs of their survival rates and mean lengths, with a two-stage bootstrap interval over runs and
episodes, and its difference to the reference, plus the per-seed rows.

Policies are paired only on the same episodes under the same settings (task, configuration,
parameters): anything else is refused with a message saying what differs.

Writes ``comparison.json`` and ``comparison.md`` (also printed) into ``--out`` (default: the
first input's folder), together; existing ones are refused unless ``--overwrite``
(``unirider.evaluation.outputs``' rule).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from unirider.evaluation.metrics import column
from unirider.evaluation.outputs import claim_out, json_text, safe_name, write_files
from unirider.evaluation.policies import same_baseline
from unirider.evaluation.stats import RESAMPLES, iqm_bootstrap, mcnemar_exact, newcombe_paired, paired_counts, wilson
from unirider.evaluation.streams import episode_span

#: What ``compare`` writes (``evaluate --against`` too).
COMPARISON_FILES = ("comparison.json", "comparison.md")

#: How each number was obtained, recorded in ``comparison.json``.
METHODS = {
    "survival_ci95": "Wilson score interval, 95 %",
    "survival_difference_ci95": "Newcombe (1998) square-and-add interval for paired proportions (method 10), 95 %",
    "mcnemar_p": "exact McNemar test: two-sided binomial test of the discordant pairs at 1/2",
    "iqm": "interquartile mean over runs (25 % trimmed mean) of each run's mean over the episodes",
    "iqm_ci95": f"two-stage percentile bootstrap, {RESAMPLES} resamples: runs with replacement, and the "
    "episodes with replacement (the same for every run and the reference), 95 %",
}

#: An agent's name with its training seed: ``ppo-ride-residual-lqr-s2``.
SEED_SUFFIX = re.compile(r"^(?P<method>.+)-s(?P<seed>\d+)$")


@dataclass
class Evaluated:
    """One policy's outcomes on its episodes, as evaluated."""

    name: str
    source: str
    #: The folder it was read from (None: straight from ``evaluate``).
    folder: Path | None
    #: What must agree for a pairing: task, configuration and parameter overrides.
    settings: dict[str, Any]
    #: (seed, episode index) of each row, in order.
    ids: list[tuple[int, int]]
    survived: np.ndarray
    length_s: np.ndarray
    training_seed: int | None = None
    label: str = ""

    def __post_init__(self) -> None:
        order = sorted(range(len(self.ids)), key=lambda k: self.ids[k])
        self.ids = [self.ids[k] for k in order]
        self.survived = np.asarray(self.survived, bool)[order]
        self.length_s = np.asarray(self.length_s, np.float64)[order]
        self.label = self.label or self.name

    def episodes(self) -> str:
        """The episodes in words: ``100 episodes 0–99 of the test stream (seed …)``."""
        return describe_episodes(self.ids)


def describe_episodes(ids: Sequence[tuple[int, int]]) -> str:
    """The episodes of (seed, index) pairs in words (``episode_span`` where they are one span)."""
    seeds = sorted({s for s, _ in ids})
    idx = [i for _, i in ids]
    if len(seeds) == 1 and idx == list(range(idx[0], idx[0] + len(idx))):
        return episode_span(seeds[0], idx[0], len(idx))
    plural = "s" if len(seeds) > 1 else ""
    return (
        f"{len(ids)} episodes of seed{plural} {', '.join(map(str, seeds))} "
        f"(indices {min(idx)}–{max(idx)}, not one span)"
    )


# --------------------------------------------------------------------------------------------
# Reading evaluations
# --------------------------------------------------------------------------------------------


def settings_of(meta: dict[str, Any]) -> dict[str, Any]:
    return {"task": meta.get("task"), "config": meta.get("config") or {}, "params": meta.get("params") or {}}


def from_rows(
    name: str, summary: dict[str, Any], rows: Sequence[dict[str, Any]], meta: dict[str, Any], folder: Path | None = None
) -> Evaluated:
    """A policy's outcomes from its episode rows (dicts as ``episode_metrics`` makes, or as
    read from its CSV; or ``EpisodeRows``)."""
    trained = summary.get("trained") or {}
    return Evaluated(
        name=name,
        source=str(summary.get("source", name)),
        folder=folder,
        settings=settings_of(meta),
        ids=[(int(s), int(i)) for s, i in zip(column(rows, "seed"), column(rows, "episode"), strict=True)],
        survived=np.array([s in (True, "True") for s in column(rows, "survived")], bool),
        length_s=np.array([float(t) for t in column(rows, "length_s")], np.float64),
        training_seed=trained.get("seed"),
    )


def load_evaluation(path: str | Path) -> list[Evaluated]:
    """Every policy of an evaluation folder (or of the folder of a ``summary.json``)."""
    path = Path(path)
    folder = path.parent if path.name == "summary.json" else path
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise FileNotFoundError(f"no evaluation at {path} (expected {summary_path}, written by unirider.evaluation)")
    summary = json.loads(summary_path.read_text())
    meta_path = folder / "evaluation.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    out = []
    for name, s in summary.items():
        csv_path = folder / f"episodes_{safe_name(name)}.csv"
        if not csv_path.is_file():
            raise FileNotFoundError(f"{folder}: the episode rows of {name!r} are missing ({csv_path.name})")
        with open(csv_path, newline="") as f:
            rows = list(csv.DictReader(f))
        out.append(from_rows(name, s, rows, meta, folder.resolve()))
    return out


def label_all(policies: list[Evaluated]) -> list[Evaluated]:
    """Gives each policy a unique label: its name, or ``name (folder)`` where names repeat."""
    counts: dict[str, int] = {}
    for p in policies:
        counts[p.name] = counts.get(p.name, 0) + 1
    for p in policies:
        if counts[p.name] > 1 and p.folder is not None:
            p.label = f"{p.name} ({p.folder.name})"
    seen: set[str] = set()
    for p in policies:
        while p.label in seen:
            p.label += "'"
        seen.add(p.label)
    return policies


# --------------------------------------------------------------------------------------------
# Pairing
# --------------------------------------------------------------------------------------------


def check_paired(x: Evaluated, ref: Evaluated) -> None:
    """Refuses to pair two policies not evaluated on the same episodes under the same settings."""
    if x.settings != ref.settings:
        differ = [k for k in x.settings if x.settings[k] != ref.settings.get(k)]
        raise ValueError(
            f"cannot pair {x.label!r} with {ref.label!r}: evaluated under different settings "
            + "; ".join(f"{k} {x.settings[k]!r} vs {ref.settings.get(k)!r}" for k in differ)
        )
    if x.ids != ref.ids:
        raise ValueError(
            f"cannot pair {x.label!r} ({x.episodes()}) with {ref.label!r} ({ref.episodes()}): not the same "
            "episodes; evaluate both with the same --stream (or --seed), --first-episode and --episodes"
        )


def pick_reference(x: Evaluated, refs: Sequence[Evaluated]) -> Evaluated:
    """The reference evaluation to pair ``x`` with: the one in x's folder, else the first on
    x's episodes; refuses (naming the first) when none is."""
    same_folder = [r for r in refs if x.folder is not None and r.folder == x.folder]
    for r in [*same_folder, *refs]:
        if r.settings == x.settings and r.ids == x.ids:
            return r
    check_paired(x, (same_folder or list(refs))[0])
    raise AssertionError("unreachable")


def paired(x: Evaluated, ref: Evaluated) -> dict[str, Any]:
    """The paired comparison of ``x`` against ``ref`` (on the same episodes)."""
    check_paired(x, ref)
    a, b, c, d = paired_counts(x.survived, ref.survived)
    n = len(x.ids)
    diff, lo, hi = newcombe_paired(a, b, c, d)
    return {
        "policy": x.label,
        "source": x.source,
        "training_seed": x.training_seed,
        "reference": ref.label,
        "episodes": n,
        "survival_rate": (a + b) / n,
        "survival_ci95": list(wilson(a + b, n)),
        "reference_survival_rate": (a + c) / n,
        "reference_survival_ci95": list(wilson(a + c, n)),
        "survival_difference": diff,
        "survival_difference_ci95": [lo, hi],
        "both_survived": a,
        "only_policy_survived": b,
        "only_reference_survived": c,
        "neither_survived": d,
        "mcnemar_p": mcnemar_exact(b, c),
    }


# --------------------------------------------------------------------------------------------
# Groups of training seeds
# --------------------------------------------------------------------------------------------


@dataclass
class Group:
    name: str
    members: list[str] = field(default_factory=list)


def parse_group(text: str) -> Group:
    """``NAME=MEMBER,MEMBER,…`` → a group (an argparse type)."""
    name, sep, members = text.partition("=")
    items = [m.strip() for m in members.split(",") if m.strip()]
    if not sep or not name.strip() or not items:
        raise argparse.ArgumentTypeError(f"expected NAME=MEMBER,MEMBER,… (policy names or folders), got {text!r}")
    return Group(name.strip(), items)


def matches(member: str, p: Evaluated) -> bool:
    """Whether a group member names ``p``: its label or name, the folder it was read from, its
    agent's file or the agent's run folder."""
    if member in (p.label, p.name) or same_baseline(member, p.name):
        return True
    where = Path(member).resolve()
    if p.folder is not None and where == p.folder:
        return True
    src = Path(p.source).resolve()
    return src == where or src.parent == where


def resolve_group(group: Group, pool: Sequence[Evaluated]) -> list[Evaluated]:
    runs = []
    for member in group.members:
        found = [p for p in pool if matches(member, p)]
        if len(found) != 1:
            what = (
                "matches no policy"
                if not found
                else f"matches {len(found)} policies ({', '.join(p.label for p in found)})"
            )
            raise ValueError(
                f"group {group.name!r}: member {member!r} {what}; the policies are {', '.join(p.label for p in pool)}"
            )
        if found[0] in runs:
            raise ValueError(f"group {group.name!r}: {found[0].label!r} is named twice")
        runs.append(found[0])
    return runs


def seed_groups(pool: Sequence[Evaluated]) -> list[Group]:
    """Groups of the agents whose names differ only in a trailing ``-s<seed>`` (two or more)."""
    by_method: dict[str, list[str]] = {}
    for p in pool:
        m = SEED_SUFFIX.match(p.name)
        if m:
            by_method.setdefault(m["method"], []).append(p.label)
    return [Group(method, labels) for method, labels in by_method.items() if len(labels) > 1]


def aggregate(name: str, runs: Sequence[Evaluated], ref: Evaluated | None) -> dict[str, Any]:
    """The IQM over ``runs`` (the same episodes) of survival and mean length, with intervals,
    and the difference of the survival IQM to the reference's survival rate."""
    for r in runs[1:]:
        check_paired(r, runs[0])
    if ref is not None:
        check_paired(runs[0], ref)
    survival = iqm_bootstrap(np.array([r.survived for r in runs], np.float64), None if ref is None else ref.survived)
    length = iqm_bootstrap(np.array([r.length_s for r in runs]))
    out: dict[str, Any] = {
        "group": name,
        "runs": [r.label for r in runs],
        "seeds": len(runs),
        "episodes": len(runs[0].ids),
        "reference": ref.label if ref is not None else None,
        "iqm_survival": survival["iqm"],
        "iqm_survival_ci95": survival["iqm_ci95"],
    }
    if ref is not None:
        out["iqm_survival_difference"] = survival["iqm_difference"]
        out["iqm_survival_difference_ci95"] = survival["iqm_difference_ci95"]
    out["iqm_length_s"] = length["iqm"]
    out["iqm_length_s_ci95"] = length["iqm_ci95"]
    out["per_run"] = [
        {
            "policy": r.label,
            "training_seed": r.training_seed,
            "survival_rate": float(r.survived.mean()),
            "survival_ci95": list(wilson(int(r.survived.sum()), len(r.ids))),
            "mean_length_s": float(r.length_s.mean()),
        }
        for r in runs
    ]
    return out


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


def compare(
    policies: Sequence[Evaluated], against: str = "trim_lqr", groups: Sequence[Group] = (), group_seeds: bool = False
) -> dict[str, Any]:
    """Every policy paired against the reference named ``against`` (by its name or label; a
    baseline by any of its names), and the groups' aggregates."""
    policies = label_all(list(policies))
    refs = [p for p in policies if against in (p.name, p.label)]
    if not refs:  # ``trim_lqr`` names an evaluation's ``lqr``: the reference is then called so
        refs = [p for p in policies if same_baseline(against, p.name)]
        names = {p.name for p in refs}
        against = names.pop() if len(names) == 1 else against
    if not refs:
        raise ValueError(
            f"no policy named {against!r} to compare against (have {', '.join(p.label for p in policies)}): "
            "name one with --against"
        )
    others = [p for p in policies if p not in refs]
    groups = [*groups, *(seed_groups(others) if group_seeds else [])]
    if not others:
        raise ValueError(f"nothing to compare with {against!r}: give the evaluations of other policies too")
    pairs = [paired(p, pick_reference(p, refs)) for p in others]
    aggregates = []
    for g in groups:
        runs = resolve_group(g, others)
        aggregates.append(aggregate(g.name, runs, pick_reference(runs[0], refs)))
    ref = pick_reference(others[0], refs)
    return {
        "reference": against,
        "episodes": ref.episodes(),
        "settings": ref.settings,
        "methods": METHODS,
        "pairs": pairs,
        "groups": aggregates,
    }


def _pct(p: float, ci: Sequence[float], digits: int = 1) -> str:
    return f"{100 * p:.{digits}f} % [{100 * ci[0]:.{digits}f}, {100 * ci[1]:.{digits}f}]"


def _points(d: float, ci: Sequence[float]) -> str:
    return f"{100 * d:+.1f} [{100 * ci[0]:+.1f}, {100 * ci[1]:+.1f}]"


def markdown(result: dict[str, Any]) -> str:
    """``comparison.md``: the paired table, then one line and one table per group."""
    ref = result["reference"]
    lines = [
        f"Paired against `{ref}` on {result['episodes']}. Survival: Wilson 95 % interval; difference "
        "(percentage points): Newcombe's paired 95 % interval; p: exact McNemar test.",
        "",
        f"| policy | survival | {ref} survival | difference (points) "
        f"| discordant: only policy / only {ref} survived | McNemar p |",
        "|---|---|---|---|---|---|",
    ]
    for p in result["pairs"]:
        lines.append(
            f"| {p['policy']} | {_pct(p['survival_rate'], p['survival_ci95'])} "
            f"| {_pct(p['reference_survival_rate'], p['reference_survival_ci95'])} "
            f"| {_points(p['survival_difference'], p['survival_difference_ci95'])} "
            f"| {p['only_policy_survived']} / {p['only_reference_survived']} | {p['mcnemar_p']:.3g} |"
        )
    for g in result["groups"]:
        line = f"**{g['group']} ({g['seeds']} seeds): IQM survival {_pct(g['iqm_survival'], g['iqm_survival_ci95'])}"
        if g.get("reference"):
            difference = _points(g["iqm_survival_difference"], g["iqm_survival_difference_ci95"])
            line += f", {difference} points against {g['reference']}"
        lo, hi = g["iqm_length_s_ci95"]
        line += f"; IQM mean length {g['iqm_length_s']:.2f} s [{lo:.2f}, {hi:.2f}]**"
        lines += ["", line + " (IQM over runs, two-stage bootstrap over runs and episodes).", ""]
        lines += ["| run | training seed | survival | mean length (s) |", "|---|---|---|---|"]
        for r in g["per_run"]:
            seed = "–" if r["training_seed"] is None else r["training_seed"]
            survival = _pct(r["survival_rate"], r["survival_ci95"])
            lines.append(f"| {r['policy']} | {seed} | {survival} | {r['mean_length_s']:.2f} |")
    return "\n".join(lines) + "\n"


def comparison_files(result: dict[str, Any]) -> dict[str, str]:
    return {"comparison.json": json_text(result), "comparison.md": markdown(result)}


def write_comparison(out: Path, result: dict[str, Any], overwrite: bool = False) -> None:
    """Writes ``comparison.json`` and ``comparison.md`` into ``out`` together (``outputs``'
    rule: an earlier comparison there is refused unless ``overwrite``)."""
    write_files(out, comparison_files(result), overwrite, COMPARISON_FILES)


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation.compare") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "inputs",
        nargs="+",
        metavar="DIR_OR_SUMMARY",
        help="evaluation folders of unirider.evaluation (or their summary.json)",
    )
    ap.add_argument("--against", default="trim_lqr", help="the reference policy's name (default trim_lqr)")
    ap.add_argument(
        "--group",
        type=parse_group,
        action="append",
        default=[],
        metavar="NAME=MEMBER,…",
        help="runs of one method (policy names, input folders or run folders), aggregated by IQM (repeatable)",
    )
    ap.add_argument(
        "--group-seeds", action="store_true", help="group the agents whose names differ only in a trailing -s<seed>"
    )
    ap.add_argument(
        "--out", default=None, help="folder for comparison.json and comparison.md (default: the first input's)"
    )
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier comparison in --out")
    ap.add_argument("--quiet", action="store_true", help="do not print the comparison")
    args = ap.parse_args(argv)
    first = Path(args.inputs[0])
    out = Path(args.out) if args.out else (first.parent if first.name == "summary.json" else first)
    try:
        with claim_out(out, args.overwrite, COMPARISON_FILES):  # held to the end: a second comparison is refused
            policies = [p for path in args.inputs for p in load_evaluation(path)]
            result = compare(policies, args.against, args.group, args.group_seeds)
            write_comparison(out, result, args.overwrite)
    except (ValueError, OSError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
