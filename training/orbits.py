"""The speed frontier of the periodic orbits: for each thigh-torque limit, the highest wheel
speed ω with a feasible orbit (``unirider.control.orbit`` with its default margins), found by
sweeping ω upward in steps from 10 rad/s until no orbit meets the margins and limits, with the
peak torques and the least saddle force along each curve, and whether an orbit exists at the
paper's 10π rad/s.

    python -m training.orbits --out docs/figures/orbit_frontier.png

The PNG is written whole or not at all; an existing file is kept unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import unirider
from unirider import control

PAPER_SPEED = 10 * math.pi


def summary(o: dict[str, Any]) -> dict[str, float]:
    """Peak |τ| per torque and the least saddle and pedal forces of an orbit."""
    peaks = np.abs(o["tau"]).max(axis=0)
    return {
        "omega": o["omega"],
        "peak_tau_b": float(peaks[0]),
        "peak_tau_t": float(peaks[1:].max()),
        "min_f_saddle": float(o["f_saddle"].min()),
        "min_pedal": float(o["pedal_forces"].min()),
    }


def sweep(tau_t_max: float, start: float, step: float, stop: float) -> tuple[list[dict[str, float]], bool]:
    """Feasible orbits from ``start`` upward by ``step`` until the first infeasible speed (or
    ``stop``), and whether an orbit exists at 10π."""
    model = unirider.Model({"tau_t_max": tau_t_max})
    rows: list[dict[str, float]] = []
    omega = start
    while omega <= stop + 1e-9:
        o = control.orbit(omega, model)
        if not o["feasible"]:
            break
        rows.append(summary(o))
        omega += step
    at_paper = bool(control.orbit(PAPER_SPEED, model)["feasible"])
    return rows, at_paper


def draw(curves: dict[float, list[dict[str, float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(13, 4))
    limits = sorted(curves)
    ax0.plot(limits, [curves[t][-1]["omega"] if curves[t] else np.nan for t in limits], "o-")
    ax0.axhline(PAPER_SPEED, color="k", ls=":", lw=1, label="10π rad/s (the paper)")
    ax0.set_xlabel("thigh torque limit τt_max (N·m)")
    ax0.set_ylabel("highest ω with an orbit (rad/s)")
    ax0.legend(fontsize=8)
    for t in limits:
        w = [r["omega"] for r in curves[t]]
        ax1.plot(w, [r["peak_tau_t"] for r in curves[t]], label=f"τt_max {t:.0f}: thighs")
        ax1.plot(w, [r["peak_tau_b"] for r in curves[t]], ls="--", color=ax1.lines[-1].get_color(), label="body")
        ax2.plot(w, [r["min_f_saddle"] for r in curves[t]], label=f"τt_max {t:.0f}")
    ax1.set_xlabel("ω (rad/s)")
    ax1.set_ylabel("peak |τ| (N·m)")
    ax1.legend(fontsize=7)
    ax2.set_xlabel("ω (rad/s)")
    ax2.set_ylabel("least saddle force (N)")
    ax2.legend(fontsize=7)
    for ax in (ax0, ax1, ax2):
        ax.grid(alpha=0.3)
    fig.suptitle("Periodic orbits with the default margins: the speed frontier")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp, dpi=100)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.orbits", description=__doc__.split("\n\n")[0])
    ap.add_argument("--limits", nargs="+", type=float, default=[150.0, 200.0, 250.0, 300.0],
                    help="thigh torque limits τt_max (N·m)")  # fmt: skip
    ap.add_argument("--start", type=float, default=10.0, help="first speed (rad/s)")
    ap.add_argument("--step", type=float, default=1.0, help="speed step (rad/s)")
    ap.add_argument("--stop", type=float, default=60.0, help="last speed tried (rad/s)")
    ap.add_argument("--out", type=Path, default=Path("results/orbit_frontier.png"))
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    a = ap.parse_args(argv)
    if a.out.exists() and not a.overwrite:
        print(f"python -m training.orbits: error: {a.out} exists: pass --overwrite to replace it", flush=True)
        return 2
    if not (0 < a.step and 1.0 <= a.start <= a.stop <= 100.0):
        print("python -m training.orbits: error: need 1 <= --start <= --stop <= 100 and --step > 0", flush=True)
        return 2
    curves: dict[float, list[dict[str, float]]] = {}
    least_at_paper = None
    for t in sorted(a.limits):
        rows, at_paper = sweep(t, a.start, a.step, a.stop)
        curves[t] = rows
        top = rows[-1] if rows else None
        print(
            f"tau_t_max {t:5.0f} N·m: highest ω {top['omega'] if top else float('nan'):5.1f} rad/s"
            + (f" (peak τt {top['peak_tau_t']:.0f}, τb {top['peak_tau_b']:.0f} N·m, least f_saddle {top['min_f_saddle']:.0f} N)" if top else "")
            + f"; orbit at 10π: {'yes' if at_paper else 'no'}",
            flush=True,
        )  # fmt: skip
        if at_paper and least_at_paper is None:
            least_at_paper = t
    draw(curves, a.out)
    print(f"least tau_t_max with an orbit at 10π: {least_at_paper if least_at_paper is not None else 'none of those tried'}")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
