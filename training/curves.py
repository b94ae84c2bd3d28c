"""Learning curves of training runs: validation survival and mean return against environment
steps and against wall time, the mean over seeds with a band from the worst to the best seed,
and the trim LQR (and the planner) on the same validation episodes as horizontal lines.

    python -m training.curves runs/ppo-ride-s0 runs/ppo-ride-s1 runs/ppo-ride-s2 \\
        runs/sac-ride-s0 --out docs/figures/learning_curves.png

Each run folder is what ``training.train`` writes: ``evaluations.jsonl`` (one row per
evaluation: ``timesteps``, ``wall_s``, ``survival_rate``, ``mean_return``) and ``config.json``.
Runs are grouped by their name without the ``-s<seed>`` suffix. The baselines ride the first
``eval_episodes`` episodes of the validation stream under the runs' own environment
configuration, as the evaluations did. The PNG is written whole or not at all, and an existing
file is kept unless ``--overwrite``.

Runs of the ``suite`` (``--task suite``, one policy for every task: ``training.mixture``) are
drawn one panel per task, the validation success of that task (survival; on ``track``
following the reference) against steps, beside a panel of the mean over the tasks against
steps and one against wall time; the baselines ride each task's validation episodes
(``training.mixture.validate``) where they can (the orbit LQR has no line on ``balance`` and
``track``, which it cannot ride).
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from unirider._core import CONTROLLERS
from unirider.evaluation.outputs import png_bytes, write_bytes
from unirider.evaluation.policies import Policy, baseline, canonical, find_name, metavar, name_type
from unirider.evaluation.rollouts import run_episodes
from unirider.evaluation.streams import VALIDATION_SEED

from training import mixture


@dataclass
class Run:
    name: str
    group: str
    steps: np.ndarray
    wall_s: np.ndarray
    survival: np.ndarray
    mean_return: np.ndarray
    config: dict
    #: CPU seconds of the process at each evaluation (NaN for runs that did not record them).
    cpu_s: np.ndarray | None = None
    #: Suite runs: task → validation success at each evaluation, and their mean ("mean").
    success: dict[str, np.ndarray] = field(default_factory=dict)

    def first_pass(self, level: float) -> int | None:
        """The first evaluation whose survival exceeds ``level`` (a baseline's), or None."""
        above = np.flatnonzero(self.survival > level)
        return int(above[0]) if len(above) else None


def read_run(folder: Path) -> Run:
    """A run's evaluations; ``ValueError`` naming what is missing."""
    folder = Path(folder)
    evals, cfg_path = folder / "evaluations.jsonl", folder / "config.json"
    if not evals.is_file() or not cfg_path.is_file():
        raise ValueError(f"{folder} is not a training run (needs evaluations.jsonl and config.json)")
    rows = [json.loads(line) for line in evals.read_text().splitlines() if line.strip()]
    if not rows:
        raise ValueError(f"{evals} has no evaluations")
    rows.sort(key=lambda r: r["timesteps"])
    config = json.loads(cfg_path.read_text())
    name = folder.name
    if config.get("task") == mixture.SUITE:  # survival: the mean success over the tasks
        success = {t: np.array([r[f"success_{t}"] for r in rows], float) for t in config["mixture"]}
        success["mean"] = np.array([r["mean_success"] for r in rows], float)
        return Run(
            name=name,
            group=re.sub(r"-s\d+$", "", name),
            steps=np.array([r["timesteps"] for r in rows], float),
            wall_s=np.array([r["wall_s"] for r in rows], float),
            survival=success["mean"],
            mean_return=np.full(len(rows), np.nan),
            config=config,
            cpu_s=np.array([r.get("cpu_s", np.nan) for r in rows], float),
            success=success,
        )
    return Run(
        name=name,
        group=re.sub(r"-s\d+$", "", name),
        steps=np.array([r["timesteps"] for r in rows], float),
        wall_s=np.array([r["wall_s"] for r in rows], float),
        survival=np.array([r["survival_rate"] for r in rows], float),
        mean_return=np.array([r["mean_return"] for r in rows], float),
        config=config,
        cpu_s=np.array([r.get("cpu_s", np.nan) for r in rows], float),
    )


def band(
    runs: Sequence[Run], x: str, y: str, points: int = 200
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(grid, mean, low, high) of ``y`` over the seeds, each seed interpolated on a common grid
    of ``x`` up to the shortest run's end (no seed is extrapolated)."""
    end = min(getattr(r, x)[-1] for r in runs)
    start = max(getattr(r, x)[0] for r in runs)
    grid = np.linspace(start, end, points) if end > start else np.array([end])
    ys = np.stack([np.interp(grid, getattr(r, x), getattr(r, y)) for r in runs])
    return grid, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def baseline_levels(runs: Sequence[Run], names: Sequence[str]) -> dict[str, tuple[float, float]]:
    """(survival, mean return) of each baseline on the runs' validation episodes."""
    cfg = runs[0].config
    episodes = int(cfg.get("eval_episodes", 32))
    out = {}
    for name in names:
        policy: Policy = baseline(name)
        eps = run_episodes(
            policy, cfg.get("task", "ride"), episodes, VALIDATION_SEED, 0, 2, cfg.get("env_config") or {}
        )
        out[name] = (float(np.mean([e.truncated for e in eps])), float(np.mean([e.rewards.sum() for e in eps])))
    return out


def suite_levels(runs: Sequence[Run], names: Sequence[str]) -> dict[str, dict[str, float]]:
    """Each baseline's validation success per task of the suite runs (and their mean, where it
    rides every task), on the runs' validation episodes and training configuration."""
    cfg = runs[0].config
    out: dict[str, dict[str, float]] = {}
    for name in names:
        levels: dict[str, float] = {}
        for task in cfg["mixture"]:
            try:
                row = mixture.validate(baseline(name), {task: 1}, int(cfg["eval_episodes"]), 2, cfg.get("env_config"))
            except ValueError:  # a controller that cannot ride the task (the orbit LQR standing still)
                continue
            levels[task] = row[f"success_{task}"]
        if len(levels) == len(cfg["mixture"]):
            levels["mean"] = float(np.mean(list(levels.values())))
        out[name] = levels
    return out


def draw_suite(runs: Sequence[Run], levels: dict[str, dict[str, float]], path: Path) -> None:
    """One panel per task (validation success against steps), the mean over the tasks against
    steps and against wall time; mean over seeds, band from the worst to the best seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.group, []).append(r)
    tasks = list(runs[0].config["mixture"])
    panels = [(t, "steps") for t in tasks] + [("mean", "steps"), ("mean", "wall_s")]
    cols = 4
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), sharey=True, squeeze=False)
    for ax, (task, x) in zip(axes.flat, panels, strict=False):
        scale, xlabel = (1e-6, "environment steps (millions)") if x == "steps" else (1 / 60, "wall time (minutes)")
        for group, members in groups.items():
            for m in members:
                m.survival = m.success[task]
            grid, mean, lo, hi = band(members, x, "survival")
            (line,) = ax.plot(grid * scale, mean, label=f"{group} ({len(members)} seed{'s' * (len(members) > 1)})")
            if len(members) > 1:
                ax.fill_between(grid * scale, lo, hi, color=line.get_color(), alpha=0.2)
            for m in members:
                m.survival = m.success["mean"]
        for k, (name, value) in enumerate(levels.items()):
            if task in value:
                ax.axhline(value[task], color="k", ls=("--", ":", "-.")[k % 3], lw=1, label=label(name))
        ax.set_title("mean over the tasks" if task == "mean" else f"{task}" + (" (tracked)" if task == "track" else ""))
        ax.set_xlabel(xlabel)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("validation success")
    axes.flat[len(tasks)].legend(fontsize=8, loc="lower right")
    fig.suptitle("One policy for the suite: validation success per task (mean over seeds; band: worst to best seed)")
    fig.tight_layout()
    write_bytes(path, png_bytes(fig, dpi=100))


#: The baselines' lines in the legend (by the baseline's own name; others by theirs).
LABELS = {"trim_lqr": "trim LQR", "mpc": "planner (MPC)"}


def label(name: str) -> str:
    return LABELS.get(canonical(name), name)


def draw(runs: Sequence[Run], levels: dict[str, tuple[float, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.group, []).append(r)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharey="row")
    for col, (x, xlabel, scale) in enumerate((("steps", "environment steps (millions)", 1e-6),
                                              ("wall_s", "wall time (minutes)", 1 / 60))):  # fmt: skip
        for row, (y, ylabel, k) in enumerate(
            (("survival", "validation survival", 0), ("mean_return", "mean return", 1))
        ):
            ax = axes[row, col]
            for group, members in groups.items():
                grid, mean, lo, hi = band(members, x, y)
                (line,) = ax.plot(grid * scale, mean, label=f"{group} ({len(members)} seed{'s' * (len(members) > 1)})")
                if len(members) > 1:
                    ax.fill_between(grid * scale, lo, hi, color=line.get_color(), alpha=0.2)
            for name, value in levels.items():
                style = "--" if canonical(name) == "trim_lqr" else ":"
                ax.axhline(value[k], color="k", ls=style, lw=1, label=label(name))
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Learning curves (mean over seeds; band: worst to best seed)")
    fig.tight_layout()
    write_bytes(path, png_bytes(fig, dpi=100))


def pass_lines(runs: Sequence[Run], level: float) -> list[str]:
    """When each run first exceeds the trim LQR's validation survival ``level`` (steps, wall
    and CPU seconds since training began), its peak, the lowest survival after the peak and the
    last; and the median time over the runs of each group (a run that never passes counts as
    infinitely late)."""
    lines, groups = [], {}
    for r in runs:
        k = r.first_pass(level)
        peak = int(np.argmax(r.survival))
        after = float(r.survival[peak:].min())
        tail = f"peak {r.survival[peak]:.2f}, lowest after it {after:.2f}, last {r.survival[-1]:.2f}"
        if k is None:
            groups.setdefault(r.group, []).append((np.inf, np.inf, np.inf))
            lines.append(f"{r.name}: never above the trim LQR ({level:.3f}); {tail}")
            continue
        cpu = r.cpu_s[k] if r.cpu_s is not None else float("nan")
        groups.setdefault(r.group, []).append((r.steps[k], r.wall_s[k], cpu))
        lines.append(
            f"{r.name}: above the trim LQR ({level:.3f}) at {r.steps[k]:.0f} steps, {r.wall_s[k]:.0f} s wall, "
            f"{cpu:.0f} s CPU; {tail}"
        )
    for group, times in groups.items():
        steps, wall, cpu = np.median(np.array(times), axis=0)
        passing = sum(np.isfinite(t[0]) for t in times)
        lines.append(
            f"{group}: median over {len(times)} seed(s) ({passing} passing): {steps:.0f} steps, {wall:.0f} s wall, "
            f"{cpu:.0f} s CPU"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.curves", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders written by training.train")
    ap.add_argument("--out", type=Path, default=Path("results/learning_curves.png"))
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    ap.add_argument(
        "--baselines",
        nargs="*",
        default=["trim_lqr", "mpc"],
        type=name_type(CONTROLLERS, "baseline"),
        metavar=metavar(CONTROLLERS),
        help="horizontal lines (default: the trim LQR and the planner)",
    )
    a = ap.parse_args(argv)
    if a.out.exists() and not a.overwrite:
        print(f"python -m training.curves: error: {a.out} exists: pass --overwrite to replace it", flush=True)
        return 2
    try:
        runs = [read_run(f) for f in a.runs]
    except (ValueError, json.JSONDecodeError, KeyError) as e:
        print(f"python -m training.curves: error: {e}", flush=True)
        return 2
    tasks = {r.config.get("task") for r in runs}
    if len(tasks) > 1:
        print(f"python -m training.curves: error: the runs are of different tasks {sorted(map(str, tasks))}")
        return 2
    if tasks == {mixture.SUITE}:
        suite = suite_levels(runs, a.baselines)
        draw_suite(runs, suite, a.out)
        for name, value in suite.items():
            print(f"{label(name)}: validation success " + ", ".join(f"{t} {v:.2f}" for t, v in value.items()))
        for r in runs:
            last = ", ".join(f"{t} {v[-1]:.2f}" for t, v in r.success.items())
            print(f"{r.name}: last validation success {last} at {r.steps[-1]:.0f} steps, {r.wall_s[-1] / 60:.1f} min")
        print(f"wrote {a.out}")
        return 0
    levels = baseline_levels(runs, a.baselines)
    draw(runs, levels, a.out)
    for name, (surv, ret) in levels.items():
        print(f"{label(name)}: validation survival {surv:.2f}, mean return {ret:.0f}")
    for r in runs:
        print(f"{r.name}: last survival {r.survival[-1]:.2f} at {r.steps[-1]:.0f} steps, {r.wall_s[-1] / 60:.1f} min")
    trim = find_name("trim_lqr", list(levels))
    if trim is not None:
        for line in pass_lines(runs, levels[trim][0]):
            print(line)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
