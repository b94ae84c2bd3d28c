"""Riders as data: the parameters of a body, and a policy's survival over a grid of bodies.

    python -m unirider.evaluation.bodies table   # the tables of docs/bodies.md: from_body(1.70, 60)
                                                 # against the defaults, and a few bodies' parameters
    python -m unirider.evaluation.bodies grid --policy trim_lqr \\
        --policy runs/ppo-ride-residual-lqr-bodies-s0/model.zip \\
        --episodes 16 --out results/bodies   # survival heat maps over height × mass
    python -m unirider.evaluation.bodies summary results/bodies/grid.json   # survival by region, with intervals

``grid`` runs every policy on the same episodes of every body of a height × mass grid: body
(h, m) is the environment with ``config={"bodies": {"height": h, "mass": m}}`` (its trims, its
trim-LQR gains and its observation scaling are its own), episodes ``0 … episodes − 1`` of the
test stream (the same seeds, so the same draws of speed, crank angle and noise, for every body
and policy). It writes ``grid.json`` (per policy and body: episodes survived, Wilson 95 %
interval, mean length, termination reasons) and ``survival_<policy>.png`` (the heat map; the
training range of an agent trained on randomized bodies is outlined), into ``--out`` together
(``unirider.evaluation.outputs``' rule: an earlier grid there is refused unless ``--overwrite``,
and replaced only once the new one is complete).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import unirider
from unirider.evaluation import cluster
from unirider.evaluation.agents import limit_torch_threads, load_all
from unirider.evaluation.outputs import claim_out, json_text, png_bytes, safe_name, write_files
from unirider.evaluation.policies import BASELINES, Policy, is_baseline
from unirider.evaluation.rollouts import TERMINATIONS, ChunkExecutor, add_progress_arg, chunk_results
from unirider.evaluation.stats import bootstrap_means, percentile_interval, wilson
from unirider.evaluation.streams import add_stream_args, check_episodes, chosen_seed, int_at_least

#: The bodies of docs/bodies.md: children, the spec's adult, tall and heavy adults.
TABLE_BODIES = ((1.20, 25.0), (1.30, 30.0), (1.50, 45.0), (1.70, 60.0), (1.90, 100.0), (1.95, 110.0))
#: The symbols of the bodies table.
TABLE_SYMBOLS = ("l_t", "l_c", "l_s", "r_w", "r_p", "m_h", "m_b", "m_t", "J_b", "J_t", "tau_b_max")


def differences() -> list[tuple[str, float, float, float]]:
    """(symbol, from_body(1.70, 60), default, relative difference) for every numeric parameter."""
    derived, default = unirider.Model.from_body(1.70, 60.0).params, unirider.Model().params
    rows = []
    for name, d in default.items():
        if isinstance(d, str):
            continue
        rows.append((name, derived[name], d, abs(derived[name] - d) / abs(d)))
    return rows


def table_text() -> str:
    """The two Markdown tables of docs/bodies.md."""
    lines = [
        "| symbol | from_body(1.70, 60) | default (spec §7) | relative difference |",
        "|---|---|---|---|",
    ]
    exact = []
    for name, d, s, rel in differences():
        if rel < 1e-12:
            exact.append(f"`{name}`")
        else:
            lines.append(f"| `{name}` | {d:.6g} | {s:g} | {100 * rel:.2f} % |")
    lines.append(f"| every other symbol ({', '.join(exact)}) | | | < 1e-12 |")
    lines += ["", "| height (m) | mass (kg) | " + " | ".join(f"`{s}`" for s in TABLE_SYMBOLS) + " | W (N) |"]
    lines.append("|---|---|" + "---|" * (len(TABLE_SYMBOLS) + 1))
    for h, m in TABLE_BODIES:
        p = unirider.Model.from_body(h, m).params
        batch = unirider._core.Batch(1, "balance", seed=0, num_threads=1, config={"bodies": {"height": h, "mass": m}})
        cells = " | ".join(f"{p[s]:.3g}" for s in TABLE_SYMBOLS)
        lines.append(f"| {h:.2f} | {m:.0f} | {cells} | {batch.rider_weights()[0]:.0f} |")
    return "\n".join(lines)


#: Most values along one axis of a grid (each cell is a body's trims and episodes).
MAX_AXIS = 1000


def axis(lo: float, hi: float, step: float, name: str = "axis") -> list[float]:
    """lo, lo + step, … up to hi (rounded to the grid's own precision); ``ValueError`` naming
    ``name`` (the flag, ``--heights``) unless lo <= hi are finite and step > 0 gives at most
    ``MAX_AXIS`` values (step 0 with lo = hi: the one value)."""
    for what, v in (("LO", lo), ("HI", hi), ("STEP", step)):
        if not np.isfinite(v):
            raise ValueError(f"{name}: {what} = {v} must be a finite number")
    if lo > hi:
        raise ValueError(f"{name}: LO = {lo:g} must be <= HI = {hi:g}")
    if step < 0 or (step == 0 and hi > lo):
        raise ValueError(f"{name}: STEP = {step:g} must be > 0 (or 0 with LO = HI, one value)")
    if hi == lo:
        return [round(lo, 6)]
    n = int(np.floor((hi - lo) / step + 1e-9))
    if n + 1 > MAX_AXIS:
        raise ValueError(f"{name}: {lo:g} to {hi:g} in steps of {step:g} is {n + 1} values, at most {MAX_AXIS}")
    return [round(lo + i * step, 6) for i in range(n + 1)]


class AxisAction(argparse.Action):
    """``--heights LO HI STEP``: the values of ``axis``, refused by argparse (naming the flag)
    before any work."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option=None):
        try:
            setattr(namespace, self.dest, axis(*values, name=self.option_strings[0]))
        except ValueError as e:
            raise argparse.ArgumentError(self, str(e).removeprefix(f"{self.option_strings[0]}: ")) from None


def check_bodies(heights: Sequence[float], masses: Sequence[float]) -> None:
    """Refuses (``ValueError``, before any episode) a grid with a body the body model does not
    support (``Model.from_body``'s ranges)."""
    for h in (min(heights), max(heights)):
        for m in (min(masses), max(masses)):
            try:
                unirider.Model.from_body(h, m)
            except ValueError as e:
                raise ValueError(f"the body {h:g} m, {m:g} kg of --heights and --masses: {e}") from None


def survived(episodes: Sequence[Any]) -> np.ndarray:
    return np.array([ep.truncated and not ep.terminated for ep in episodes], bool)


def outcomes(episodes: Sequence[Any]) -> tuple[np.ndarray, list[float], list[str]]:
    """What a cell keeps of a chunk of episodes: who survived, the lengths (s), the ends of the falls."""
    alive = survived(episodes)
    return (
        alive,
        [ep.length_s for ep in episodes],
        [ep.termination for ep, up in zip(episodes, alive, strict=True) if not up],
    )


def evaluate_grid(
    policies: Sequence[Policy],
    heights: Sequence[float],
    masses: Sequence[float],
    task: str = "ride",
    episodes: int = 20,
    seed: int = 0,
    num_threads: int = 2,
    config: dict | None = None,
    progress: bool = True,
    executor: ChunkExecutor | None = None,
) -> dict[str, Any]:
    """Every policy on episodes 0 … episodes − 1 of ``seed`` for every body (module doc);
    ``executor``: run the chunks there (``cluster.RayExecutor``), every cell's at once, recorded
    in the result."""
    check_episodes(seed, 0, episodes)
    if not len(heights) or not len(masses):
        raise ValueError(f"a grid needs at least one height and one mass (got {len(heights)} and {len(masses)})")
    result: dict[str, Any] = {
        "task": task,
        "episodes": episodes,
        "seed": seed,
        "heights": list(heights),
        "masses": list(masses),
        "config": config or {},
        "policies": {},
    }
    for p in policies:
        result["policies"][p.name] = {"controller": p.controller, "cells": [], "wall_s": 0.0}
    total, done = len(heights) * len(masses), 0
    # Body by body, every policy: the body's trims and gains are then built once. Here the
    # cells run one after another as they are taken; an executor starts every cell's tasks now.
    cells = {
        (h, m, p.name): chunk_results(outcomes, p, task, episodes, seed, 0, num_threads,
                                      {**(config or {}), "bodies": {"height": h, "mass": m}}, executor=executor)
        for h in heights for m in masses for p in policies
    }  # fmt: skip
    try:
        for h in heights:
            for m in masses:
                for p in policies:
                    t0 = time.perf_counter()
                    # Chunk by chunk, keeping each episode's outcome, length and end only.
                    alive: list[np.ndarray] = []
                    lengths: list[float] = []
                    ends: list[str] = []
                    for ok, lengths_, ends_ in cells.pop((h, m, p.name)):
                        alive.append(ok)
                        lengths += lengths_
                        ends += ends_
                    ok = np.concatenate(alive)
                    lo, hi = wilson(int(ok.sum()), len(ok))
                    cell = {
                        "height": h,
                        "mass": m,
                        "survived": int(ok.sum()),
                        "episodes": len(ok),
                        "survival": float(ok.mean()),
                        "survival_ci95": [lo, hi],
                        "mean_length_s": float(np.mean(lengths)),
                        "terminations": {name: ends.count(name) for name in TERMINATIONS if ends.count(name)},
                        # Episode by episode (episode k is the same start in every cell), for the
                        # intervals of `summary`, which resample episodes, not cells.
                        "outcomes": ok.astype(int).tolist(),
                    }
                    entry = result["policies"][p.name]
                    entry["cells"].append(cell)
                    entry["wall_s"] += time.perf_counter() - t0
                done += 1
                if progress:
                    print(f"\r{done}/{total} bodies", end="", file=sys.stderr, flush=True)
    finally:
        for rest in cells.values():  # an error or Ctrl-C: the cells not taken stop (their tasks cancelled)
            rest.close()
    if progress:
        print(file=sys.stderr)
    if executor is not None:
        result["ray"] = executor.record()
    return result


def survival_matrix(result: dict[str, Any], name: str) -> np.ndarray:
    """(heights, masses) survival fractions of one policy."""
    hs, ms = result["heights"], result["masses"]
    grid = np.full((len(hs), len(ms)), np.nan)
    for c in result["policies"][name]["cells"]:
        grid[hs.index(c["height"]), ms.index(c["mass"])] = c["survival"]
    return grid


#: The regions of the summary: name → which bodies (height m, mass kg) it holds.
REGIONS: dict[str, Any] = {
    "every body": lambda h, m: True,
    "mass 25–40 kg": lambda h, m: m <= 40,
    "mass 45–60 kg": lambda h, m: 45 <= m <= 60,
    "mass 65–110 kg": lambda h, m: m >= 65,
    "height 1.20–1.30 m, mass ≥ 45 kg": lambda h, m: h <= 1.30 + 1e-9 and m >= 45,
    "height ≥ 1.50 m, mass ≥ 45 kg": lambda h, m: h >= 1.50 - 1e-9 and m >= 45,
}


def region_outcomes(result: dict[str, Any], name: str, region: Any) -> np.ndarray:
    """(episodes,) the share of the region's bodies that episode k survived, per episode."""
    cells = [c for c in result["policies"][name]["cells"] if region(c["height"], c["mass"])]
    return np.mean([c["outcomes"] for c in cells], axis=0)


def summary_text(result: dict[str, Any]) -> str:
    """Survival by region for every policy, and each policy's difference from the first one.

    Episode k starts alike in every body (the same seed), so the bodies of a region are not
    independent samples: the intervals are percentile bootstraps over the episodes (each
    replicate redraws episodes, every body of an episode kept together), the difference paired
    on them."""
    names = list(result["policies"])
    head = ["region", "bodies", *(f"{n} survival [95 % CI]" for n in names)]
    head += [f"{n} − {names[0]} (points) [95 % CI]" for n in names[1:]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, region in REGIONS.items():
        count = sum(region(c["height"], c["mass"]) for c in result["policies"][names[0]]["cells"])
        if count == 0:
            continue
        per = {n: region_outcomes(result, n, region) for n in names}
        row = [label, str(count)]
        for n in names:
            lo, hi = percentile_interval(bootstrap_means(per[n]))[:, 0]
            row.append(f"{100 * per[n].mean():.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]")
        for n in names[1:]:
            d = per[n] - per[names[0]]
            lo, hi = percentile_interval(bootstrap_means(d))[:, 0]
            row.append(f"{100 * d.mean():+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def training_range(policy: Policy) -> dict[str, Any] | None:
    """The ``bodies`` an agent was trained on (from its ``config.json``), if any."""
    env = policy.meta.get("env_config") or {}
    return env.get("bodies") if isinstance(env, dict) else None


def heat_map(result: dict[str, Any], name: str, trained_on: dict[str, Any] | None) -> bytes:
    """The survival heat map of one policy as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    hs, ms = result["heights"], result["masses"]
    grid = 100 * survival_matrix(result, name)
    fig, ax = plt.subplots(figsize=(1.2 + 0.48 * len(ms), 1.0 + 0.36 * len(hs)), dpi=110)
    im = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
    for i in range(len(hs)):
        for j in range(len(ms)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(ms)), [f"{m:g}" for m in ms], fontsize=7)
    ax.set_yticks(range(len(hs)), [f"{h:.2f}" for h in hs], fontsize=7)
    ax.set_xlabel("mass (kg)")
    ax.set_ylabel("height (m)")
    if 1.70 in hs and 60.0 in ms:
        ax.add_patch(Rectangle((ms.index(60.0) - 0.5, hs.index(1.70) - 0.5), 1, 1, fill=False, lw=1.5, ec="black"))
    if trained_on is not None:
        (h0, h1), (m0, m1) = _span(trained_on["height"]), _span(trained_on["mass"])
        x0, x1 = np.interp([m0, m1], ms, range(len(ms)))
        y0, y1 = np.interp([h0, h1], hs, range(len(hs)))
        ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0 + 1, y1 - y0 + 1, fill=False, lw=1.5, ls="--", ec="navy"))
    n = result["episodes"]
    ax.set_title(f"{name}: survival (%) of {n} episodes of 10 s per body", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    fig.tight_layout()
    return png_bytes(fig)


def _span(value: Any) -> tuple[float, float]:
    """[lo, hi] or one number, as (lo, hi)."""
    if isinstance(value, (int, float)):
        return float(value), float(value)
    return float(value[0]), float(value[1])


#: What ``grid`` writes into ``--out`` (and replaces there with ``--overwrite``).
GRID_FILES = ("grid.json", "survival_*.png")


def parser(prog: str = "python -m unirider.evaluation.bodies") -> argparse.ArgumentParser:
    """The command's arguments."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("table", help="print the tables of bodies and their parameters (docs/bodies.md)")
    sm = sub.add_parser("summary", help="survival by region of a grid.json, with intervals")
    sm.add_argument("grid", help="the grid.json of `grid`")
    g = sub.add_parser("grid", help="survival of policies over a height × mass grid (heat maps)")
    g.add_argument(
        "--policy", action="append", help=f"{', '.join(BASELINES)} or PATH.zip (repeatable; default trim_lqr)"
    )
    g.add_argument("--task", default="ride", choices=unirider.TASKS)
    g.add_argument("--heights", type=float, nargs=3, action=AxisAction, default=axis(1.20, 1.95, 0.05),
                   metavar=("LO", "HI", "STEP"), help="m (default 1.20 1.95 0.05)")  # fmt: skip
    g.add_argument("--masses", type=float, nargs=3, action=AxisAction, default=axis(25.0, 110.0, 5.0),
                   metavar=("LO", "HI", "STEP"), help="kg (default 25 110 5)")  # fmt: skip
    g.add_argument("--episodes", type=int_at_least(1), default=20, help="episodes per body and policy")
    add_stream_args(g)
    g.add_argument("--num-threads", type=int_at_least(1), default=2)
    g.add_argument("--out", default="results/bodies")
    g.add_argument("--overwrite", action="store_true")
    g.add_argument("--trust", action="store_true", help="load agent folders that do not match their manifest")
    cluster.add_ray_args(g)
    add_progress_arg(g)
    return ap


def main(argv: Sequence[str] | None = None, prog: str = "python -m unirider.evaluation.bodies") -> int:
    ap = parser(prog)
    args = ap.parse_args(argv)
    if args.command == "table":
        print(table_text())
        return 0
    if args.command == "summary":
        import json

        try:
            print(summary_text(json.loads(Path(args.grid).read_text())))
        except (OSError, ValueError, KeyError) as e:
            print(f"{prog}: error: {args.grid}: {e}", file=sys.stderr)
            return 2
        return 0
    try:
        heights, masses = args.heights, args.masses
        check_bodies(heights, masses)
        out = Path(args.out)
        specs = args.policy or ["trim_lqr"]
        if not all(map(is_baseline, specs)):  # the baselines need no torch
            limit_torch_threads()
        with claim_out(out, args.overwrite, GRID_FILES):  # held to the end: a second grid into it is refused
            policies = [p for _, p in load_all(specs, args.trust)]
            t0 = time.perf_counter()
            result = evaluate_grid(
                policies, heights, masses, args.task, args.episodes, chosen_seed(args), args.num_threads,
                progress=args.progress, executor=cluster.from_args(args),
            )  # fmt: skip
            result["wall_s"] = time.perf_counter() - t0
            files: dict[str, str | bytes] = {"grid.json": json_text(result)}
            for p in policies:
                files[f"survival_{safe_name(p.name)}.png"] = heat_map(result, p.name, training_range(p))
            write_files(out, files, args.overwrite, GRID_FILES)
    except (ValueError, OSError, ImportError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    for name in result["policies"]:
        grid = survival_matrix(result, name)
        print(f"{name}: mean survival {100 * np.nanmean(grid):.1f} % over {grid.size} bodies")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
