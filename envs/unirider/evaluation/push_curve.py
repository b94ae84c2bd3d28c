"""The recovery curve: survival against the impulse of one push, and the push tolerance.

    python -m unirider.evaluation push-curve --policy trim_lqr --policy mpc --episodes 50 --out results/push

Every policy rides the same test episodes (``--stream test`` by default) of the ``push`` task
at each impulse of a fixed grid (``IMPULSES``: 0, 5, 10, … 40 N·s): one push of that impulse,
0.1 s long, exactly at 2 s (``push_interval = 0``), forward or backward as each episode draws
(even odds), and the episode ends at 5 s (``CURVE_TIME_LIMIT``), 2.9 s after the push ends.
Survival at each impulse gets its Wilson 95 % interval. An episode *recovers* a push when the
policy rides it both unpushed (impulse 0) and pushed: the recovered fraction is taken over the
episodes the policy rides unpushed, so that a push is not blamed for the falls that happen
without it (the trim LQR falls in ~9 % of unpushed 5 s episodes). The **push tolerance** of a
policy is the largest impulse of the grid up to which every impulse is recovered in at least
90 % of those episodes (``TOLERANCE_RATE``): one number per policy, 0 where the first push
above 0 already fails, None where no episode is ridden unpushed.

Writes ``push_curve.json`` (policy → per impulse: episodes, survived, rate, interval; and the
tolerance), ``push_curve.md`` (the table, also printed), ``push_curve.png`` (the curves) and
``push_curve_settings.json``, together, under the rule of every ``--out``
(``unirider.evaluation.outputs``).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unirider._core import CONFIG_FIELDS
from unirider.evaluation import cluster
from unirider.evaluation.agents import limit_torch_threads, load_all
from unirider.evaluation.outputs import claim_out, json_text, png_bytes, write_files
from unirider.evaluation.policies import Policy, is_baseline, ridden_config
from unirider.evaluation.rollouts import (
    ChunkExecutor,
    Episode,
    add_progress_arg,
    check_config,
    chunk_results,
    parse_json,
    progress_bar,
)
from unirider.evaluation.stats import wilson
from unirider.evaluation.streams import (
    TEST_SEED,
    add_stream_args,
    check_episodes,
    chosen_seed,
    episode_span,
    int_at_least,
)

#: The impulses of the curve (N·s).
IMPULSES = tuple(float(j) for j in range(0, 45, 5))
#: The one push's start (s) and the episodes' end (s).
PUSH_TIME = 2.0
CURVE_TIME_LIMIT = 5.0
#: Survival a push must keep to count as recovered.
TOLERANCE_RATE = 0.9
#: What ``push-curve`` writes into ``--out`` (and replaces there with ``--overwrite``).
CURVE_FILES = ("push_curve.json", "push_curve.md", "push_curve.png", "push_curve_settings.json")
#: The largest impulse a push may have (N·s): the declared bound of ``push_impulse_max``.
MAX_IMPULSE = next(f for f in CONFIG_FIELDS if f["name"] == "push_impulse_max")["high"][0]


def check_impulses(impulses: Sequence[float]) -> list[float]:
    """The impulses of a curve, ascending; ``ValueError`` unless each is a number in
    [0, ``MAX_IMPULSE``] N·s (and there is one)."""
    values = list(impulses)
    if not values:
        raise ValueError("impulses: give at least one impulse (N·s)")
    for j in values:
        if isinstance(j, (bool, np.bool_)) or not isinstance(j, (int, float, np.integer, np.floating)):
            raise ValueError(f"impulses: {j!r} is not a number of N·s")
        if not (np.isfinite(j) and 0.0 <= j <= MAX_IMPULSE):
            raise ValueError(f"impulses: {j:g} N·s must lie in [0, {MAX_IMPULSE:g}] N·s (push_impulse_max's bound)")
    return sorted(float(j) for j in values)


def check_curve(impulses: Sequence[float], config: dict | None = None, params: dict | None = None) -> None:
    """Refuses, before any episode runs, a curve whose episodes at some impulse cannot be built
    (``rollouts.check_config`` on each impulse's configuration), naming the impulse."""
    for j in sorted({0.0, *impulses}):
        try:
            check_config("push", curve_config(j, config), params)
        except ValueError as e:
            raise ValueError(f"the push curve at {j:g} N·s: {e}") from None


def curve_config(impulse: float, config: dict | None = None) -> dict[str, Any]:
    """The ``push`` task's overrides for one push of ``impulse`` N·s at ``PUSH_TIME``."""
    return {
        "time_limit": CURVE_TIME_LIMIT,
        **(config or {}),
        "push_interval": 0.0,
        "push_start": PUSH_TIME,
        "push_impulse_min": impulse,
        "push_impulse_max": impulse,
    }


def survivals(
    policy: Policy,
    impulse: float,
    episodes: int,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    progress: bool = False,
    executor: ChunkExecutor | None = None,
) -> np.ndarray:
    """(episodes,) whether each episode survived one push of ``impulse`` (N·s)."""
    out: list[bool] = []
    with progress_bar(f"{policy.name} at {impulse:g} N·s", progress) as bar:
        cfg = curve_config(impulse, config)
        for chunk in chunk_results(survived, policy, "push", episodes, seed, 0, num_threads, cfg, params, bar,
                                   None, executor):  # fmt: skip
            out += chunk
    return np.array(out, bool)


def survived(episodes: Sequence[Episode]) -> list[bool]:
    """Whether each episode of a chunk rode to its end."""
    return [bool(ep.truncated and not ep.terminated) for ep in episodes]


def tolerance(impulses: Sequence[float], rates: Sequence[float], threshold: float = TOLERANCE_RATE) -> float | None:
    """The largest impulse up to which every impulse's rate is ≥ ``threshold`` (the grid in
    ascending order); None if the first already falls short."""
    best = None
    for j, r in sorted(zip(impulses, rates, strict=True)):
        if not r >= threshold:  # NaN (nothing to recover) falls short too
            break
        best = j
    return best


def curve(
    policy: Policy,
    episodes: int,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    impulses: Sequence[float] = IMPULSES,
    progress: bool = False,
    executor: ChunkExecutor | None = None,
) -> dict[str, Any]:
    """One policy's curve: per impulse the episodes, survivals and their rate with its Wilson
    interval, and the recovered fraction: of the episodes the policy rides unpushed (impulse
    0, always run), those it also rides through the push. The tolerance is taken on the
    recovered fraction, so that a push is not blamed for the falls that happen without it.
    Impulses after the first that no episode survives are not run (they count as 0)."""
    grid = sorted({0.0, *(float(j) for j in impulses)})
    unpushed = survivals(policy, 0.0, episodes, seed, num_threads, config, params, progress, executor)
    base = int(unpushed.sum())
    points = []
    dead = False
    for j in grid:
        ran = not dead
        if j == 0.0:
            ok = unpushed
        else:
            ok = (
                survivals(policy, j, episodes, seed, num_threads, config, params, progress, executor)
                if ran
                else np.zeros(episodes, bool)
            )
        k, kept = int(ok.sum()), int((ok & unpushed).sum())
        points.append({
            "impulse": j, "episodes": episodes, "survived": k, "rate": k / episodes,
            "rate_ci95": list(wilson(k, episodes)), "recovered": kept / base if base else float("nan"),
            "recovered_ci95": list(wilson(kept, base)), "run": ran,
        })  # fmt: skip
        dead = dead or k == 0
    return {"points": points, "unpushed_survived": base, "tolerance": tolerance(grid, [p["recovered"] for p in points])}


def tolerance_text(t: float | None) -> str:
    return "none (rides no episode unpushed)" if t is None else f"{t:g} N·s"


def markdown(result: dict[str, dict[str, Any]]) -> str:
    """Survival (%) with its interval and the recovered fraction per policy and impulse, with
    the tolerance."""
    names = list(result)
    impulses = [p["impulse"] for p in result[names[0]]["points"]]
    head = (
        "| impulse (N·s) | "
        + " | ".join(f"{n}: survived [95 % CI]; recovered" for n in names)
        + " |\n|---|"
        + "---|" * len(names)
    )
    rows = []
    for i, j in enumerate(impulses):
        cells = []
        for n in names:
            p = result[n]["points"][i]
            lo, hi = p["rate_ci95"]
            rec = "–" if p["recovered"] != p["recovered"] else f"{100 * p['recovered']:.0f} %"
            cells.append(
                f"{100 * p['rate']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]; {rec}" + ("" if p["run"] else " (not run)")
            )
        rows.append(f"| {j:g} | " + " | ".join(cells) + " |")
    rows.append(
        "| **push tolerance** | " + " | ".join(f"**{tolerance_text(result[n]['tolerance'])}**" for n in names) + " |"
    )
    return "\n".join([head, *rows])


def figure(result: dict[str, dict[str, Any]]) -> bytes:
    """Survival against impulse with the Wilson intervals, one line per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for name, r in result.items():
        j = np.array([p["impulse"] for p in r["points"]])
        rate = np.array([p["rate"] for p in r["points"]])
        ci = np.array([p["rate_ci95"] for p in r["points"]])
        line = ax.plot(j, 100 * rate, "o-", label=f"{name} (tolerance {tolerance_text(r['tolerance'])})")[0]
        ax.fill_between(j, 100 * ci[:, 0], 100 * ci[:, 1], color=line.get_color(), alpha=0.15)
    ax.axhline(100 * TOLERANCE_RATE, color="grey", lw=0.8, ls="--")
    ax.set(xlabel="impulse of one push at 2 s (N·s)", ylabel="episodes survived (%)", ylim=(-3, 103))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return png_bytes(fig)


def push_curve(
    policies: Sequence[str | Policy],
    episodes: int = 50,
    seed: int = TEST_SEED,
    num_threads: int = 2,
    out: str | None = None,
    config: dict | None = None,
    params: dict | None = None,
    impulses: Sequence[float] = IMPULSES,
    overwrite: bool = False,
    trust: bool = False,
    progress: bool = False,
    quiet: bool = False,
    executor: ChunkExecutor | None = None,
) -> dict[str, dict[str, Any]]:
    """Every policy's curve on the same episodes; the files under ``out`` (if given) together;
    ``executor``: run the chunks there (``cluster.RayExecutor``), recorded in the settings."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    check_episodes(seed, 0, episodes)
    impulses = check_impulses(impulses)
    # ``out`` is held from here to the end: a second run into it meanwhile is refused.
    with claim_out(Path(out), overwrite, CURVE_FILES) if out is not None else contextlib.nullcontext():
        check_curve(impulses, config, params)
        loaded = load_all(policies, trust)
        for _, policy in loaded:  # every policy's batch builds before any episode runs
            check_config("push", ridden_config(policy, curve_config(0.0, config)), params, policy.controller)
        result = {
            p.name: curve(p, episodes, seed, num_threads, config, params, impulses, progress, executor)
            for _, p in loaded
        }
        table = markdown(result)
        if out is not None:
            write_files(
                Path(out),
                curve_files(result, table, episodes, seed, impulses, config, params, executor),
                overwrite,
                CURVE_FILES,
            )
    if not quiet:
        print(table)
    return result


def curve_files(
    result: dict[str, dict[str, Any]],
    table: str,
    episodes: int,
    seed: int,
    impulses: Sequence[float],
    config: dict | None,
    params: dict | None,
    executor: ChunkExecutor | None = None,
) -> dict[str, str | bytes]:
    """What ``push_curve`` writes: name → text or bytes (the settings name the cluster's
    nodes that ran each chunk, with ``executor``)."""
    settings = {
        "episodes": episodes,
        "seed": seed,
        "impulses": list(impulses),
        "push_time_s": PUSH_TIME,
        "time_limit_s": CURVE_TIME_LIMIT,
        "config": config or {},
        "params": params or {},
        **({"ray": executor.record()} if executor is not None else {}),
    }
    text = (
        f"One push at {PUSH_TIME:g} s (0.1 s, forward or backward), episodes end at {CURVE_TIME_LIMIT:g} s; "
        f"{episode_span(seed, 0, episodes)}.\n\n{table}\n"
    )
    return {
        "push_curve.json": json_text(result),
        "push_curve.md": text,
        "push_curve.png": figure(result),
        "push_curve_settings.json": json_text(settings),
    }


def parse_impulses(text: str) -> list[float]:
    """An argparse type: comma-separated impulses in N·s, each in [0, ``MAX_IMPULSE``]."""
    try:
        return check_impulses([float(v) for v in text.split(",") if v.strip()])
    except ValueError as e:
        message = str(e) if "impulses:" in str(e) else f"expected comma-separated impulses in N·s, got {text!r}"
        raise argparse.ArgumentTypeError(message.removeprefix("impulses: ")) from None


def parser(prog: str = "python -m unirider.evaluation push-curve") -> argparse.ArgumentParser:
    """The command's arguments."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", action="append", help="as for the evaluation (repeatable; default: trim_lqr)")
    ap.add_argument("--episodes", type=int_at_least(1), default=50, help="episodes per policy and impulse (>= 1)")
    ap.add_argument(
        "--impulses", type=parse_impulses, default=list(IMPULSES), help="comma-separated N·s (default 0,5,…,40)"
    )
    add_stream_args(ap)
    ap.add_argument("--num-threads", type=int_at_least(1), default=2)
    ap.add_argument("--out", default="results/push", help="output folder")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument(
        "--trust", action="store_true", help="load agent folders whose files do not match their manifest.json"
    )
    ap.add_argument("--config", type=parse_json, help="environment overrides (JSON object or file)")
    ap.add_argument("--params", type=parse_json, help="model parameter overrides (JSON object or file)")
    cluster.add_ray_args(ap)
    add_progress_arg(ap)
    return ap


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation push-curve") -> int:
    ap = parser(prog)
    args = ap.parse_args(argv)
    specs = args.policy or ["trim_lqr"]
    if not all(map(is_baseline, specs)):
        limit_torch_threads()
    try:
        push_curve(
            specs,
            args.episodes,
            chosen_seed(args),
            args.num_threads,
            args.out,
            args.config,
            args.params,
            args.impulses,
            args.overwrite,
            args.trust,
            args.progress,
            executor=cluster.from_args(args),
        )
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    return 0
