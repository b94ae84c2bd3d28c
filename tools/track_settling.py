"""How fast riders settle on a new reference speed: the numbers behind ``track``'s criterion.

    python -m tools.track_settling                        # trim LQR, planner, ppo-ride: 100 episodes each
    python -m tools.track_settling --policy mpc --episodes 200 --held-out

Each policy rides ``track``'s test episodes (the default body, or the suite's held-out bodies
with ``--held-out``). For every change of the reference it survives (a step, or a ramp: its
grid moves, ``metrics.reference_changes``) and that is followed by a quiet stretch of at least
``--quiet`` s, it measures the settling time: from the change's end until the ground speed,
averaged over ``metrics.TRACK_WINDOW`` s, stays within a tolerance of the reference up to the
next change. Printed per policy, kind of change and tolerance: the changes counted, the median
and 90th percentile of the settling time, and the fraction that never settles. These choose
``metrics.TRACK_SETTLE`` and ``metrics.TRACK_TOLERANCE`` (docs/results.md).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
import unirider
from unirider.evaluation.agents import limit_torch_threads, load_policy
from unirider.evaluation.ceiling import task_config
from unirider.evaluation.metrics import OBS_SPEED_ERROR, TRACK_WINDOW, reference_changes
from unirider.evaluation.rollouts import Episode, run_episodes
from unirider.evaluation.streams import TEST_SEED, int_at_least

TOLERANCES = (0.1, 0.2, 0.3)


def settling(ep: Episode, r_w: float, quiet: float) -> list[tuple[str, float, list[float]]]:
    """(kind, span s, settling time s per tolerance of ``TOLERANCES``) of each survived change
    of ``ep`` followed by at least ``quiet`` s without another."""
    dt = ep.control_period
    omega = ep.col("omega_ref")
    error = ep.obs[:, OBS_SPEED_ERROR].astype(np.float64) * r_w
    window = max(1, round(TRACK_WINDOW / dt))
    means = np.convolve(error, np.ones(window) / window, mode="valid")  # means[i]: rows i … i + window − 1
    changes = reference_changes(omega, dt)
    out = []
    for i, (first, last) in enumerate(changes):
        end = changes[i + 1][0] if i + 1 < len(changes) else len(omega)
        fell = ep.terminated and i + 1 == len(changes)
        if fell or (end - last) * dt < quiet:
            continue
        stretch = np.abs(means[last : end - window + 1])
        times = []
        for tol in TOLERANCES:
            off = np.flatnonzero(stretch > tol)
            if not len(off):
                times.append(0.0)  # within the tolerance from the change's end on
            elif off[-1] == len(stretch) - 1:
                times.append(float("inf"))  # still off when the next change starts: never settled
            else:
                times.append((int(off[-1]) + 1) * dt)
        out.append(("ramp" if last > first else "step", (end - last) * dt, times))
    return out


def report(name: str, eps: list[Episode], quiet: float) -> list[str]:
    r_w_default = unirider.Model().params["r_w"]
    found = [c for ep in eps for c in settling(ep, ep.r_w or r_w_default, quiet)]
    survival = np.mean([ep.truncated and not ep.terminated for ep in eps])
    lines = [f"{name}: {len(eps)} episodes, survival {100 * survival:.0f} %, {len(found)} changes measured"]
    for kind in ("step", "ramp"):
        times = np.array([t for k, _, t in found if k == kind]).reshape(-1, len(TOLERANCES))
        if not len(times):
            continue
        cells = []
        for j, tol in enumerate(TOLERANCES):
            settled = times[np.isfinite(times[:, j]), j]
            never = 1 - len(settled) / len(times)
            median, p90 = (np.median(settled), np.percentile(settled, 90)) if len(settled) else (np.nan, np.nan)
            cells.append(f"±{tol} m/s: {median:.2f} / {p90:.2f} s, never {100 * never:.0f} %")
        lines.append(f"  {kind} ({len(times)}): median / p90 settling  " + "; ".join(cells))
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.track_settling", description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", action="append", help="policies (repeatable; default trim_lqr, mpc, agent:ppo-ride)")
    ap.add_argument("--episodes", type=int_at_least(1), default=100)
    ap.add_argument("--seed", type=int, default=TEST_SEED)
    ap.add_argument("--held-out", action="store_true", help="the suite's held-out bodies (default: the default body)")
    ap.add_argument("--quiet", type=float, default=2.5, help="the least quiet time after a change that is measured (s)")
    ap.add_argument("--num-threads", type=int_at_least(1), default=2)
    args = ap.parse_args(argv)
    limit_torch_threads()
    config = task_config("track") if args.held_out else task_config("track", None)
    for spec in args.policy or ["trim_lqr", "mpc", "agent:ppo-ride"]:
        policy = load_policy(spec)
        eps = run_episodes(policy, "track", args.episodes, args.seed, num_threads=args.num_threads, config=config)
        print("\n".join(report(policy.name, eps, args.quiet)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
