"""The README's main job: a short version of everything, with defaults, in a few minutes.

    python -m training.main                      # writes under results/

1. trains a residual PPO agent on the trim-scheduled LQR (``--timesteps``, default 1 000 000);
2. evaluates it and both LQR baselines on the same ``--episodes`` episodes of the ride task (the
   test stream; the training's evaluation callback uses the validation stream);
3. draws the paper's figures 11–16 and an animation for one episode of the LQR and of the agent;
4. runs the paper's scenario (θ̇w(0) = 10π rad/s) with both baselines.

The full comparison (docs/results.md) uses ``training.train`` and ``unirider.evaluation`` with
the budgets stated there.

Each run replaces the previous one's results under ``--out``: the agent (``agent/``, replaced
once the new one is trained) and the evaluation files, so the job can be run again as is.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from unirider.evaluation.outputs import OutInUseError, locked, write_json
from unirider.evaluation.streams import int_at_least


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m training.main", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results")
    ap.add_argument("--episodes", type=int_at_least(1), default=50, help="evaluation episodes per policy")
    ap.add_argument("--timesteps", type=int_at_least(0), default=1_000_000, help="residual PPO budget (0: no training)")
    ap.add_argument("--num-envs", type=int_at_least(1), default=16)
    ap.add_argument("--num-threads", type=int_at_least(1), default=2)
    ap.add_argument("--seconds", type=float, default=3.0, help="length of the figures and animations")
    ap.add_argument("--time-limit", type=float, default=None, help="episode length override (s), for quick checks")
    ap.add_argument("--animation", default="gif", choices=["gif", "mp4", "none"])
    ap.add_argument("--no-progress", action="store_true")
    return ap.parse_args(argv)


def train_agent(args: argparse.Namespace, out: Path, config: dict | None) -> dict[str, Any]:
    """Step 1: residual PPO on the trim LQR into ``out/agent`` (replacing the job's previous one)."""
    from training.train import TrainConfig, train

    print(f"[1/4] residual PPO on the trim LQR, {args.timesteps} timesteps, {args.num_envs} envs")
    cfg = TrainConfig(
        algo="ppo",
        residual="trim_lqr",
        timesteps=args.timesteps,
        num_envs=args.num_envs,
        num_threads=args.num_threads,
        out=str(out / "agent"),
        eval_freq=max(args.timesteps // 3, 1),
        eval_episodes=min(args.episodes, 16),
        checkpoint_freq=0,
        env_config=dict(config or {}),
        progress_bar=not args.no_progress,
        overwrite=True,  # the main job replaces its own previous agent
    )
    return train(cfg)


def draw_figures(args: argparse.Namespace, out: Path, policies: list[str], config: dict | None) -> dict[str, Any]:
    """Step 3: the paper's figures and an animation for one episode of the LQR and of the agent."""
    from unirider.evaluation.figures import make_figures

    print("\n[3/4] figures and animations")
    figures = {}
    for spec in policies[:1] + policies[2:]:
        name = "agent" if spec.endswith(".zip") else spec
        figures[name] = make_figures(
            spec, "ride", 0, out / "figures" / name, args.seconds, args.animation, config=config, overwrite=True
        )  # the main job replaces its own previous figures
        print(f"  {out / 'figures' / name}/")
    return figures


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    out = Path(args.out)
    try:
        with locked(out):  # held for the whole job: a second main job into --out meanwhile is refused
            return run_job(args, out)
    except OutInUseError as e:
        print(f"python -m training.main: error: {e}", file=sys.stderr)
        return 2


def run_job(args: argparse.Namespace, out: Path) -> int:
    """``main``'s four steps into ``out`` (held)."""
    from unirider.evaluation.cli import evaluate

    from training.paper import run_paper

    config = {"time_limit": args.time_limit} if args.time_limit else None
    t0 = time.perf_counter()
    policies: list[str] = ["trim_lqr", "split_lqr"]
    record = None
    if args.timesteps > 0:
        record = train_agent(args, out, config)
        policies.append(str(out / "agent" / "model.zip"))
    print(f"[2/4] evaluation, {args.episodes} episodes per policy")
    # The job replaces its own previous evaluation (overwrite).
    summary = evaluate(policies, "ride", args.episodes, out=out, num_threads=args.num_threads, config=config,
                       progress=not args.no_progress, overwrite=True)  # fmt: skip
    figures = draw_figures(args, out, policies, config)
    print("[4/4] the paper's scenario (θ̇w(0) = 10π rad/s)")
    paper = run_paper(
        out / "paper", time_limit=args.time_limit or 10.0, quiet=False, overwrite=True
    )  # its own previous one
    wall = time.perf_counter() - t0
    train_record = record and {k: record.get(k) for k in ("wall_s", "timesteps_done", "final_eval", "out")}
    job = {"wall_s": wall, "episodes": args.episodes, "timesteps": args.timesteps, "train": train_record,
           "summary": summary, "figures": figures, "paper": paper}  # fmt: skip
    write_json(out / "main.json", job)
    print(f"\nDone in {wall:.0f} s: {out}/summary.md, {out}/figures/, {out}/paper/paper.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
