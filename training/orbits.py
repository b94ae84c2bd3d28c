"""The speed frontier of the periodic orbits: for each thigh-torque limit, the highest wheel
speed ω with a feasible orbit (``unirider.control.orbit`` with its default margins), found by
sweeping ω upward in steps from 10 rad/s until no orbit meets the margins and limits, with the
peak torques and the least saddle force along each curve, and whether an orbit exists at the
paper's 10π rad/s.

    python -m training.orbits --out docs/figures/orbit_frontier.png
    python -m training.orbits --rides 250     # the orbit LQR at 10π with tau_t_max = 250 N·m
    python -m training.orbits --least 200 250 # bisect the least thigh limit with an orbit at 10π

``--rides TAU`` builds the orbit LQR at 10π with that thigh limit and rides it for 10 s (RK4 at
2 ms, the orbit's control steps, pedal rule "project") from the orbit's own start, from that
start perturbed by θs +0.02, θh +0.02, θb −0.03 rad and θ̇w +0.4 rad/s, and from the paper's
start (every angle 0, θ̇w = 10π); it prints when each of the environment's end rules would
first end the ride.

The PNG is written whole or not at all; an existing file is kept unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import unirider
from unirider import control
from unirider.evaluation.outputs import png_bytes, write_bytes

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


START_PERTURBATION = (np.array([0.0, 0.02, 0.02, -0.03]), np.array([0.4, 0.0, 0.0, 0.0]))


def least_limit(lo: float, hi: float, steps: int = 4) -> tuple[float, float]:
    """Bisects [lo, hi] N·m (no orbit at 10π with lo, one with hi) ``steps`` times: the last
    thigh limit without an orbit at 10π and the first with one."""

    def found(t: float) -> bool:
        return bool(control.orbit(PAPER_SPEED, unirider.Model({"tau_t_max": t}))["feasible"])

    if found(lo) or not found(hi):
        raise ValueError(f"need no orbit at 10π with {lo} N·m and one with {hi} N·m")
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if found(mid) else (mid, hi)
        print(f"  without {lo:.3f}, with {hi:.3f} N·m", flush=True)
    return lo, hi


def rides(tau_t_max: float, seconds: float = 10.0) -> None:
    """The orbit LQR at 10π from three starts (module doc), judged by the environment's end rules."""
    model = unirider.Model({"tau_t_max": tau_t_max})
    lqr = control.OrbitLQR(PAPER_SPEED, model)
    o = lqr.orbit()
    defaults = {f["name"]: f["default"]["ride"] for f in unirider._core.CONFIG_FIELDS}
    half = model.params["saddle_half_length"]
    print(f"orbit at 10π with tau_t_max {tau_t_max:.0f} N·m: feasible {o['feasible']}, peak |τ| b/tL/tR "
          + " / ".join(f"{x:.0f}" for x in np.abs(o["tau"]).max(axis=0)) + " N·m")  # fmt: skip
    dq, dqd = START_PERTURBATION
    starts = {
        "the orbit's start": (np.asarray(o["q"][0]), np.asarray(o["qd"][0])),
        "the orbit's start, perturbed": (np.asarray(o["q"][0]) + dq, np.asarray(o["qd"][0]) + dqd),
        "the paper's start": (np.zeros(4), np.array([PAPER_SPEED, 0.0, 0.0, 0.0])),
    }
    for name, (q0, qd0) in starts.items():
        lqr.reset(q0)
        run = model.simulate(
            q0, qd0, t_end=seconds, dt=0.002, controller=lqr, control_period=o["dt_control"], pedal_mode="project"
        )
        t, q = np.asarray(run["t"]), np.asarray(run["q"])
        ends = {
            "slid off": np.abs(np.asarray(run["cp"])) > half,
            "lifted off": np.asarray(run["f_saddle"]) <= 0,
            "saddle angle": np.abs(q[:, 1]) > defaults["theta_s_limit"],
            "body angle": np.abs(q[:, 3]) > defaults["theta_b_limit"],
        }
        first = {k: float(t[np.argmax(v)]) for k, v in ends.items() if v.any()}
        if first:
            verdict = "ends at " + ", ".join(f"{k} {v:.3f} s" for k, v in sorted(first.items(), key=lambda kv: kv[1]))
        elif run.get("stopped"):
            verdict = f"stopped at {t[-1]:.3f} s: {run['stopped']}"
        else:
            verdict = (
                f"rides {t[-1]:.1f} s (least saddle force {np.min(run['f_saddle']):.0f} N, "
                f"largest |cp| {np.max(np.abs(run['cp'])) * 1000:.0f} mm, "
                f"least pedal force {np.min(run['pedal_forces']):.1f} N)"
            )
        print(f"  from {name}: {verdict}", flush=True)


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
    write_bytes(path, png_bytes(fig, dpi=100))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.orbits", description=__doc__.split("\n\n")[0])
    ap.add_argument("--limits", nargs="+", type=float, default=[150.0, 200.0, 250.0, 300.0],
                    help="thigh torque limits τt_max (N·m)")  # fmt: skip
    ap.add_argument("--start", type=float, default=10.0, help="first speed (rad/s)")
    ap.add_argument("--step", type=float, default=1.0, help="speed step (rad/s)")
    ap.add_argument("--stop", type=float, default=60.0, help="last speed tried (rad/s)")
    ap.add_argument("--out", type=Path, default=Path("results/orbit_frontier.png"))
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    ap.add_argument("--rides", type=float, metavar="TAU", help="ride the orbit LQR at 10π with tau_t_max = TAU instead")
    ap.add_argument("--least", nargs=2, type=float, metavar=("LO", "HI"),
                    help="bisect the least thigh limit with an orbit at 10π between LO and HI N·m instead")  # fmt: skip
    a = ap.parse_args(argv)
    if a.least is not None:
        try:
            lo, hi = least_limit(*a.least)
        except ValueError as e:
            print(f"python -m training.orbits: error: {e}", flush=True)
            return 2
        print(f"least tau_t_max with an orbit at 10π: in ({lo:.3f}, {hi:.3f}] N·m")
        return 0
    if a.rides is not None:
        try:
            rides(a.rides)
        except ValueError as e:  # a limit the model refuses
            print(f"python -m training.orbits: error: {e}", flush=True)
            return 2
        return 0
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
        peaks = (
            f" (peak τt {top['peak_tau_t']:.0f}, τb {top['peak_tau_b']:.0f} N·m, "
            f"least f_saddle {top['min_f_saddle']:.0f} N)"
            if top
            else ""
        )
        print(
            f"tau_t_max {t:5.0f} N·m: highest ω {top['omega'] if top else float('nan'):5.1f} rad/s{peaks}"
            f"; orbit at 10π: {'yes' if at_paper else 'no'}",
            flush=True,
        )
        if at_paper and least_at_paper is None:
            least_at_paper = t
    draw(curves, a.out)
    least = least_at_paper if least_at_paper is not None else "none of those tried"
    print(f"least tau_t_max with an orbit at 10π: {least}")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
