"""The live page's frame rate and real-time factor per policy, on one core.

    python -m tools.live_fps                      # lqr, orbit-lqr, mpc and the shipped agents, 10 s each
    python -m tools.live_fps --policy trim_lqr --seconds 20

Each policy rides ``unirider-live``'s loop (``unirider.viewer.session.RealTimeLoop``) with its
page (``unirider.viewer.live.LivePage``: the scene, the state text and the plot sent to viser
every frame, on 127.0.0.1, no browser attached) for ``--seconds``, the process pinned to one
core and torch to one thread. Reported per policy, over the whole one-second windows: the
median frames/s and real-time factor with their range [min, max], and the mean wall time of a
control step (policy and batch step) measured on the same core beforehand. The frame target
is ``--fps`` (30); real time is a factor of 1.00. Setting up a policy (the orbit LQR solves
its orbits, an agent loads torch) is not timed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Sequence

import unirider
from unirider.evaluation.agents import limit_torch_threads, shipped_agents
from unirider.evaluation.policies import is_baseline
from unirider.viewer.live import LivePage
from unirider.viewer.session import FPS, LiveRider, RealTimeLoop


def step_ms(rider: LiveRider, steps: int = 200) -> float:
    """Mean wall milliseconds of one control step (the policy's action and the batch step)."""
    rider.reset()
    start = time.perf_counter()
    for _ in range(steps):
        rider.step()
        if rider.ended is not None:
            rider.reset()
    return 1000 * (time.perf_counter() - start) / steps


def measure(policy: str, seconds: float, fps: float, task: str) -> dict[str, float]:
    rider = LiveRider(policy, task)
    per_step = step_ms(rider)
    rider.reset()
    loop = RealTimeLoop(rider, fps=fps, restart_after=0.0)
    page = LivePage(loop, policy, "127.0.0.1", 0)
    loop.on_frame = page.draw
    windows: list[tuple[float, float]] = []
    try:
        period = 1.0 / fps
        start = time.perf_counter()
        next_window = start + 1.0
        while time.perf_counter() - start < seconds:
            t = time.perf_counter()
            loop.frame(t)
            if t >= next_window:
                windows.append((loop.frame_rate, loop.factor))
                next_window += 1.0
            time.sleep(max(0.0, period - (time.perf_counter() - t)))
    finally:
        page.stop()
    rates, factors = [w[0] for w in windows], [w[1] for w in windows]
    return {
        "step_ms": per_step,
        "fps": statistics.median(rates),
        "fps_min": min(rates),
        "fps_max": max(rates),
        "factor": statistics.median(factors),
        "factor_min": min(factors),
        "factor_max": max(factors),
        "windows": len(windows),
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.live_fps", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy", action="append", help="repeatable (default: trim_lqr, orbit_lqr, mpc, the shipped agents)"
    )
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds of riding per policy (default 10)")
    ap.add_argument("--fps", type=float, default=FPS)
    ap.add_argument("--task", default="ride", choices=unirider.TASKS)
    ap.add_argument("--core", type=int, default=0, help="the core to pin the process to (default 0)")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.core})
    policies = args.policy or ["trim_lqr", "orbit_lqr", "mpc", *(f"agent:{n}" for n in shipped_agents())]
    if not all(map(is_baseline, policies)):
        limit_torch_threads()
    print(f"{args.task}, one core, {args.seconds:g} s per policy, target {args.fps:g} frames/s\n")
    print("| policy | control step (ms) | frames/s, median [min, max] | real-time factor, median [min, max] |")
    print("|---|---|---|---|")
    for policy in policies:
        m = measure(policy, args.seconds, args.fps, args.task)
        print(
            f"| {policy} | {m['step_ms']:.2f} | {m['fps']:.1f} [{m['fps_min']:.1f}, {m['fps_max']:.1f}] | "
            f"{m['factor']:.2f} [{m['factor_min']:.2f}, {m['factor_max']:.2f}] ({m['windows']} windows) |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
