"""The measured results of the two LQR baselines (spec MODEL.md §8, issue #3 item 6).

Runs the controllers in the loop of ``Model.simulate`` (RK4 1 ms, control 10 ms, 10 s) and
prints Markdown tables: the split LQR at the paper's speed and at 4 rad/s; the trim LQR at
0, 2, 4 and 6 rad/s from perturbations of θs, φ, θb and θ̇w; its sensitivity to the start
crank angle; and its highest speed. Usage: ``python -m tools.lqr_report``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

import numpy as np
import unirider
from unirider import control

DT, PERIOD, T_END, EPS = 0.001, 0.01, 10.0, 0.002
PERTURBATIONS = {
    "θs +0.02": ([0, 0.02, 0.02, 0], [0, 0, 0, 0]),
    "θs +0.05": ([0, 0.05, 0.05, 0], [0, 0, 0, 0]),
    "θs −0.05": ([0, -0.05, -0.05, 0], [0, 0, 0, 0]),
    "φ +0.2": ([0, 0, 0.2, 0], [0, 0, 0, 0]),
    "φ −0.2": ([0, 0, -0.2, 0], [0, 0, 0, 0]),
    "θb +0.1": ([0, 0, 0, 0.1], [0, 0, 0, 0]),
    "θb −0.1": ([0, 0, 0, -0.1], [0, 0, 0, 0]),
    "θ̇w +1": ([0, 0, 0, 0], [1, 0, 0, 0]),
    "θ̇w −1": ([0, 0, 0, 0], [-1, 0, 0, 0]),
}


def crossings(d: np.ndarray, eps: float = EPS) -> int:
    """Hysteresis crossings of mbp − cp (spec §5); NaN (undefined MBP) is skipped."""
    side, count = 0, 0
    for x in d:
        now = 1 if x > eps else -1 if x < -eps else 0
        if now:
            count += side != 0 and now != side
            side = now
    return count


def summary(r: dict, half_length: float, t_end: float = T_END) -> dict:
    off = np.flatnonzero(np.abs(r["cp"]) > half_length)
    survived = r["stopped"] is None and r["t"][-1] >= t_end - DT / 2 and off.size == 0
    every = round(PERIOD / DT)
    return {
        "survived": survived,
        "fell_at": None if survived else (r["t"][off[0]] if off.size else r["t"][-1]),
        "stopped": r["stopped"],
        "theta_s": np.abs(r["q"][:, 1]).max(),
        "cp_mm": 1000 * np.abs(r["cp"]).max(),
        "p_min": r["pedal_forces"].min(),
        "f_min": r["f_saddle"].min(),
        "rms": np.sqrt((r["tau"] ** 2).mean(axis=0)),
        "xps": crossings((r["mbp"] - r["cp"])[::every]) / r["t"][-1],
    }


def trim_run(model, omega, dq, dqd, theta_w0=math.pi / 2, t_end=T_END):
    c = control.TrimLQR(omega, model)
    t = control.trim(omega, theta_w0, model)
    r = model.simulate(t["q"] + dq, t["qd"] + dqd, t_end=t_end, dt=DT, controller=c, control_period=PERIOD)
    return summary(r, model.params["saddle_half_length"], t_end)


def row(name, s):
    alive = "10 s" if s["survived"] else f"falls at {s['fell_at']:.3f} s"
    rms = "/".join(f"{v:.1f}" for v in s["rms"])
    return (
        f"| {name} | {alive} | {s['theta_s']:.3f} | {s['cp_mm']:.1f} | {s['p_min']:.1f} | "
        f"{s['f_min']:.0f} | {rms} | {s['xps']:.1f} |"
    )


HEAD = (
    "| run | survival | max abs θs [rad] | max abs cp [mm] | min P [N] | min f_saddle [N] | "
    "τ RMS b/tL/tR [N·m] | crossings/s |\n|---|---|---|---|---|---|---|---|"
)


def main(argv: Sequence[str] | None = None) -> None:
    argparse.ArgumentParser(prog="python -m tools.lqr_report", description=__doc__.split("\n\n")[0]).parse_args(argv)
    model = unirider.Model()
    half = model.params["saddle_half_length"]

    print("### Split LQR (spec §8.1), from q = 0, θ̇w = ω\n")
    print(HEAD)
    for omega, label in ((10 * math.pi, "10π"), (4.0, "4")):
        r = model.simulate(np.zeros(4), [omega, 0, 0, 0], t_end=1.0, dt=DT, controller=control.SplitLQR(omega))
        s = summary(r, half, 1.0)
        print(row(f"ω = {label} rad/s", s))
        print(f"<!-- {label}: model left its reach: {s['stopped']} -->")

    print("\n### Trim LQR (spec §8.2), from the trim at θw = π/2 plus a perturbation\n")
    print(HEAD)
    for omega in (0.0, 2.0, 4.0, 6.0):
        for name, (dq, dqd) in PERTURBATIONS.items():
            print(row(f"ω = {omega:g}, {name}", trim_run(model, omega, np.array(dq, float), np.array(dqd, float))))

    print("\n### Trim LQR: start crank angle (runs surviving 10 s of 8 start angles θw0 = kπ/4)\n")
    names = list(PERTURBATIONS)
    print("| ω | " + " | ".join(names) + " |\n|---|" + "---|" * len(names))
    for omega in (2.0, 4.0):
        cells = []
        for name in names:
            dq, dqd = (np.array(v, float) for v in PERTURBATIONS[name])
            ok = [trim_run(model, omega, dq, dqd, k * math.pi / 4)["survived"] for k in range(8)]
            cells.append(
                f"{sum(ok)}/8"
                + ("" if all(ok) else " (fails from θw0 = " + ", ".join(f"{k}π/4" for k in range(8) if not ok[k]) + ")")
            )
        print(f"| {omega:g} | " + " | ".join(cells) + " |")

    print("\n### Trim LQR: speed (runs surviving 10 s from the unperturbed trim, 8 start angles)\n")
    print("| ω [rad/s] | survived | min P [N] | min f_saddle [N] |\n|---|---|---|---|")
    for omega in (5.0, 6.0, 6.5, 7.0, 7.5, 8.0, 10 * math.pi):
        runs = [trim_run(model, omega, np.zeros(4), np.zeros(4), k * math.pi / 4) for k in range(8)]
        alive = [s for s in runs if s["survived"]]
        p = f"{min(s['p_min'] for s in alive):.1f}" if alive else "–"
        f = f"{min(s['f_min'] for s in alive):.0f}" if alive else "–"
        fell = "" if alive else f" (falls by {max(s['fell_at'] for s in runs):.3f} s)"
        print(f"| {omega:.3g} | {len(alive)}/8{fell} | {p} | {f} |")


if __name__ == "__main__":
    main()
