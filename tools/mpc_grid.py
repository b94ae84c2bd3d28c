"""The planner's cost against its quality: each setting of samples × horizon on the test
episodes that the trim LQR loses (the hard ones), with the wall time it took.

    python -m tools.mpc_grid --episodes 200 --out results/mpc_grid.json
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from unirider.evaluation.outputs import OutInUseError, locked, write_json
from unirider.evaluation.policies import baseline
from unirider.evaluation.rollouts import run_episodes
from unirider.evaluation.streams import int_at_least

#: (samples, horizon) pairs tried; the default is 32 × 30.
SETTINGS = ((8, 30), (16, 30), (32, 15), (32, 30), (64, 30))


def hard_episodes(episodes: int, num_threads: int) -> list[int]:
    """The test episodes among the first ``episodes`` that the trim LQR loses."""
    return [
        e.index for e in run_episodes(baseline("trim_lqr"), episodes=episodes, num_threads=num_threads) if e.terminated
    ]


def grid(hard: Sequence[int], num_threads: int, settings=SETTINGS) -> list[dict[str, Any]]:
    rows = []
    for samples, horizon in settings:
        config = {"mpc_samples": samples, "mpc_horizon": horizon}
        start = time.perf_counter()
        rode = 0
        for k in hard:
            ep = run_episodes(baseline("mpc"), episodes=1, first=k, num_threads=num_threads, config=config)[0]
            rode += bool(ep.truncated and not ep.terminated)
        wall = time.perf_counter() - start
        rows.append({"samples": samples, "horizon": horizon, "rides": rode, "episodes": len(hard), "wall_s": wall})
        print(
            f"{samples:3d} × {horizon:2d}: rides {rode} / {len(hard)} in {wall:.1f} s "
            f"({wall / max(len(hard), 1):.2f} s per episode)",
            flush=True,
        )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.mpc_grid", description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int_at_least(1), default=200, help="test episodes searched for hard ones")
    ap.add_argument("--num-threads", type=int_at_least(1), default=2)
    ap.add_argument("--out", default=None, help="JSON of the rows (optional)")
    args = ap.parse_args(argv)
    try:
        # --out is held for the run: a second grid into it meanwhile is refused.
        with locked(Path(args.out)) if args.out else contextlib.nullcontext():
            hard = hard_episodes(args.episodes, args.num_threads)
            print(f"the trim LQR loses {len(hard)} of the first {args.episodes} test episodes: {hard}")
            rows = grid(hard, args.num_threads)
            if args.out:
                write_json(Path(args.out), {"hard_episodes": hard, "rows": rows})
    except OutInUseError as e:
        print(f"python -m tools.mpc_grid: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
