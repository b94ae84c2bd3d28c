"""Headless evaluation on fixed seeds: the same episodes for every policy.

    python -m training.evaluate --policy lqr --policy split-lqr --policy runs/ppo/model.zip \\
        --task ride --episodes 100 --num-threads 2 --out results/

Writes ``summary.json`` (policy name → metrics), ``episodes_<policy>.csv`` (one row per
episode), ``summary.md`` (the Markdown table, also printed).

Policies: ``lqr`` (trim-scheduled LQR with push-only allocation, spec §8.2), ``split-lqr``
(the paper's split LQR, §8.1), ``zero`` (no torque), or the ``.zip`` of an agent saved by
``training.train`` (its residual controller and observation normalisation are read from the
files next to it).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import time
from pathlib import Path
from typing import Any, Sequence

import unirider

from training.common import (
    EVAL_SEED,
    Policy,
    episode_metrics,
    load_policy,
    markdown_table,
    progress_bar,
    run_episodes,
    summarize,
    write_json,
)


def evaluate_policy(
    policy: Policy,
    task: str = "ride",
    episodes: int = 100,
    seed: int = EVAL_SEED,
    num_threads: int = 2,
    config: dict | None = None,
    params: dict | None = None,
    progress: bool = True,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(summary, per-episode rows) of one policy on episodes 0..episodes-1 of ``seed``."""
    model = unirider.Model(params)
    probe = unirider._core.Batch(1, task=task, seed=0, autoreset="disabled", params=params, config=config)
    max_steps = max(1, math.ceil(probe.config["time_limit"] / probe.config["control_period"] - 1e-9))
    with progress_bar(max_steps, f"{policy.name} ({episodes} episodes)", progress) as bar:
        eps = run_episodes(policy, task, episodes, seed, 0, num_threads, config, params, bar)
    rows = [episode_metrics(model, ep) for ep in eps]
    return summarize(rows), rows


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def evaluate(
    policies: Sequence[str | Policy],
    task: str = "ride",
    episodes: int = 100,
    seed: int = EVAL_SEED,
    num_threads: int = 2,
    out: str | Path | None = "results",
    config: dict | None = None,
    params: dict | None = None,
    progress: bool = True,
    quiet: bool = False,
) -> dict[str, dict[str, Any]]:
    """Evaluates every policy on the same episodes; writes the files under ``out`` (if given)."""
    summary: dict[str, dict[str, Any]] = {}
    for spec in policies:
        policy = load_policy(spec) if isinstance(spec, str) else spec
        name = policy.name
        while name in summary:
            name += "'"
        policy.name = name
        t0 = time.perf_counter()
        s, rows = evaluate_policy(policy, task, episodes, seed, num_threads, config, params, progress)
        s["wall_s"] = time.perf_counter() - t0
        s["source"] = spec if isinstance(spec, str) else name
        if policy.meta:
            s["trained"] = {k: policy.meta.get(k) for k in ("algo", "residual", "timesteps", "seed", "wall_s")}
        summary[name] = s
        if out is not None:
            write_csv(Path(out) / f"episodes_{safe_name(name)}.csv", rows)
    table = markdown_table(summary)
    if out is not None:
        out = Path(out)
        meta = {"task": task, "episodes": episodes, "seed": seed, "config": config or {}, "params": params or {}}
        write_json(out / "summary.json", summary)
        write_json(out / "evaluation.json", meta)
        (out / "summary.md").write_text(
            f"Task `{task}`, {episodes} episodes, seed {seed} (episode i = rider i of that seed).\n\n{table}\n"
        )
    if not quiet:
        print(f"\nTask {task}, {episodes} episodes, seed {seed}\n")
        print(table)
    return summary


def parse_json(text: str | None) -> dict | None:
    if not text:
        return None
    if Path(text).is_file():
        text = Path(text).read_text()
    value = json.loads(text)
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("expected a JSON object")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.evaluate", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy",
        action="append",
        help="lqr, split-lqr, zero or PATH.zip (repeatable; default: lqr and split-lqr)",
    )
    ap.add_argument("--task", default="ride", choices=["ride", "balance", "paper"])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=EVAL_SEED)
    ap.add_argument("--num-threads", type=int, default=2, help="threads stepping the batch")
    ap.add_argument("--out", default="results", help="output folder")
    ap.add_argument("--config", type=parse_json, help="environment overrides (JSON object or file)")
    ap.add_argument("--params", type=parse_json, help="model parameter overrides (JSON object or file)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    evaluate(
        args.policy or ["lqr", "split-lqr"],
        args.task,
        args.episodes,
        args.seed,
        args.num_threads,
        args.out,
        args.config,
        args.params,
        progress=not args.no_progress,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
