"""Wall time of the in-batch planner (MPC) per 10-s test episode, for the unirider on the path.

    python -m tools.mpc_episode_time push 4 1      # task, episodes, threads

Run it against two builds in turn (e.g. ``PYTHONPATH=<other build>/envs``) to compare them.
"""

from __future__ import annotations

import argparse
import time

import unirider
from unirider.evaluation.policies import baseline
from unirider.evaluation.rollouts import run_episodes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.mpc_episode_time", description=__doc__.split("\n\n")[0])
    ap.add_argument("task", nargs="?", default="ride", choices=unirider.TASKS)
    ap.add_argument("episodes", nargs="?", type=int, default=4)
    ap.add_argument("threads", nargs="?", type=int, default=2)
    args = ap.parse_args(argv)
    start = time.perf_counter()
    eps = run_episodes(baseline("mpc"), task=args.task, episodes=args.episodes, num_threads=args.threads)
    wall = time.perf_counter() - start
    rode = sum(bool(e.truncated and not e.terminated) for e in eps)
    print(
        f"{args.task} {args.episodes} episodes, {args.threads} threads: rode {rode}, {wall:.2f} s, "
        f"{wall / args.episodes:.3f} s per episode",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
