"""The paper's scenario (§V, Figs. 11–16): every angle 0 and θ̇w(0) = 10π rad/s, no noise.

    python -m training.paper --out results/paper

Runs the paper's split LQR (spec §8.1), the working baseline (trim-scheduled LQR, §8.2) and the
planner (MPC around the trim LQR) — and any agent given with ``--policy PATH.zip`` — from the
paper's start, under the pedal rules ``clip`` (the paper's literal τt ≥ 0) and ``project`` (the
environment's default: torques projected so both feet push), the planner under ``free`` too.
The working baseline also runs from its own trim posture at 10π (``start = "trim"``), and the
orbit LQR, with thighs of ``ORBIT_THIGH_LIMIT`` = 250 N·m, from the 10π orbit's own start
(``start = "orbit"``), from the paper task's first noisy orbit start (the robust ride) and from
the paper's; the planner around the orbit LQR from the paper's start (300 N·m thighs, horizon
60, 128 samples: the longest ride from it yet). ``--transient`` also plans the transient from
the paper's start onto the 10π orbit (``unirider.control.transient``, minutes) and rides it
where it reaches that start.
``--sweep`` also finds the highest wheel speed at which the planner holds the paper's upright
start for the whole run, under each pedal rule. For each run it answers the paper's questions:

- does the rider stay upright (how long, and why it ended);
- do τtL, τtR and the saddle force F stay positive (paper Fig. 13, 14);
- do MBP_w and MBP_h move in opposite phase (Fig. 15): their correlation over the run;
- do MBP and CP cross, as for the paper's skilled rider (Fig. 16): crossings per second.

Writes ``paper.json``, ``paper.md`` and, per run, the six figures in a sub-folder.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from unirider.evaluation.agents import load_policy
from unirider.evaluation.figures import plot_episode
from unirider.evaluation.metrics import crossings as count_crossings
from unirider.evaluation.outputs import staged_files, write_json
from unirider.evaluation.policies import Policy
from unirider.evaluation.rollouts import Episode, episode_batch, run_episodes
from unirider.evaluation.streams import TEST_SEED, episode_seeds

#: The paper's start: every angle 0, θ̇w = ω_ref = 10π rad/s (the paper task's speed), no noise.
PAPER_START = {
    "start": "upright",
    "noise_theta_s": 0.0,
    "noise_phi": 0.0,
    "noise_theta_b": 0.0,
    "noise_theta_w_dot": 0.0,
    "noise_theta_s_dot": 0.0,
    "noise_phi_dot": 0.0,
    "noise_theta_b_dot": 0.0,
}


def findings(ep: Episode) -> dict[str, Any]:
    """The paper's questions, answered for one run."""
    tau = ep.tau
    rows = slice(1, None) if ep.steps else slice(None)
    mbp_w, mbp_h = ep.col("mbp_w")[rows], ep.col("mbp_h")[rows]
    ok = np.isfinite(mbp_w) & np.isfinite(mbp_h)
    corr = float(np.corrcoef(mbp_w[ok], mbp_h[ok])[0, 1]) if ok.sum() >= 3 else float("nan")
    opposite = float(np.mean(np.sign(mbp_w[ok]) != np.sign(mbp_h[ok]))) if ok.any() else float("nan")
    crossings = count_crossings(ep)
    return {
        "policy": ep.policy,
        "length_s": ep.length_s,
        "time_limit_s": ep.time_limit,
        "upright": bool(ep.truncated and not ep.terminated),
        "termination": ep.termination,
        "min_tau_tL": float(tau[:, 1].min()) if ep.steps else float("nan"),
        "min_tau_tR": float(tau[:, 2].min()) if ep.steps else float("nan"),
        "tau_t_positive": bool(ep.steps and (tau[:, 1:] >= 0).all()),
        "min_f_saddle": float(ep.col("f_saddle").min()),
        "min_f_paper": float(ep.col("f_paper").min()),
        "f_positive": bool((ep.col("f_saddle") > 0).all() and (ep.col("f_paper") > 0).all()),
        "min_pedal_force": float(min(ep.col("pedal_force_L").min(), ep.col("pedal_force_R").min())),
        "pedal_violation_steps": int((ep.col("pedal_violation")[1:] > 0).sum()),
        "corr_mbp_w_mbp_h": corr,
        "opposite_sign_fraction": opposite,
        "mbp_w_h_opposite_phase": bool(math.isfinite(corr) and corr < -0.3),
        "samples": int(ok.sum()),
        "crossings": crossings,
        "crossings_per_s": crossings / ep.length_s if ep.steps else 0.0,
        "max_abs_theta_s": float(np.abs(ep.states[:, 1]).max()),
        "max_abs_cp": float(np.abs(ep.col("cp")).max()),
        # The paper's Fig. 16 shows MBP hovering near CP: how far apart they are, step by step.
        **gap_quantiles(ep.col("mbp")[rows] - ep.col("cp")[rows]),
    }


def gap_quantiles(gap: np.ndarray) -> dict[str, float]:
    """The median and 90th percentile of |MBP − CP| (m) over the steps where the MBP exists."""
    gap = np.abs(gap[np.isfinite(gap)])
    if not len(gap):
        return {"median_abs_mbp_minus_cp": float("nan"), "p90_abs_mbp_minus_cp": float("nan")}
    return {
        "median_abs_mbp_minus_cp": float(np.median(gap)),
        "p90_abs_mbp_minus_cp": float(np.quantile(gap, 0.9)),
    }


def fine_phase(name: str, t_end: float, dt: float = 0.001) -> dict[str, Any]:
    """MBP_w against MBP_h at every millisecond of the controller's own torques from the
    paper's start (``Model.simulate``: no environment pedal rule, no termination), up to
    ``t_end`` — the control-step rows of a 0.06 s fall are too few for a phase."""
    import unirider
    from unirider.control import SplitLQR, TrimLQR

    omega = 10 * math.pi
    ctrl = {"split_lqr": SplitLQR, "trim_lqr": TrimLQR}[name](omega)
    r = unirider.Model().simulate(
        [0, 0, 0, 0], [omega, 0, 0, 0], t_end=max(t_end, 2 * dt), dt=dt, controller=ctrl, control_period=0.01
    )
    w, h = np.asarray(r["mbp_w"]), np.asarray(r["mbp_h"])
    ok = np.isfinite(w) & np.isfinite(h) & (np.asarray(r["t"]) <= t_end + 1e-9)
    corr = float(np.corrcoef(w[ok], h[ok])[0, 1]) if ok.sum() >= 3 else float("nan")
    return {"fine_corr_mbp_w_mbp_h": corr, "fine_samples": int(ok.sum()), "fine_dt": dt}


#: The runs' labels (keys of ``paper.json``, folders of the figures, rows of docs/results.md)
#: keep the names the scenario first had: ``lqr-clip`` is the trim LQR under the clip rule.
RUN_LABELS = {"split_lqr": "split-lqr", "trim_lqr": "lqr"}


#: The environment's control step [s] (its default ``control_period``), the one a transient replays at.
CONTROL_PERIOD = 0.01

#: Control steps (of 10 ms) of the planned transient from the paper's start onto the 10π orbit.
TRANSIENT_STEPS = 100


def start_state(
    config: dict, params: dict, seed: int = 0, first: int = 0, task: str = "paper"
) -> tuple[np.ndarray, Any]:
    """The state ([q, q̇], 8) an episode of ``task`` starts from, and the rider's model."""
    batch = episode_batch(1, task, None, seed, first, 1, config, params)
    batch.reset(seed=episode_seeds(seed, first, 1))
    return np.asarray(batch.states())[0], batch.model


def transient_policy(omega: float, transient: dict[str, Any], model: Any, name: str = "transient") -> Policy:
    """The transient's torques (``unirider.control.transient``), one per control step, then the
    orbit LQR at ``omega`` on the observation: the ride of one episode from the transient's
    start (the policy counts its steps, so it rides one episode once)."""
    from unirider.control import OrbitLQR

    if abs(transient["dt_control"] - CONTROL_PERIOD) > 1e-12:
        raise ValueError(
            f"the transient's steps are {transient['dt_control'] * 1e3:.4g} ms, the environment's "
            f"{CONTROL_PERIOD * 1e3:g} ms: plan it at a speed whose orbit steps are 10 ms (ω = 2π / (n · 10 ms))"
        )
    tau_max = np.array([model.params["tau_b_max"], model.params["tau_t_max"], model.params["tau_t_max"]])
    planned = np.asarray(transient["tau"]) / tau_max
    lqr = OrbitLQR(omega, model)
    step = 0

    def act(obs: np.ndarray) -> np.ndarray:
        nonlocal step
        if obs.shape[0] != 1:
            raise ValueError(f"a transient is planned for one rider (got {obs.shape[0]})")
        step += 1
        if step <= len(planned):
            return planned[step - 1][None, :]
        return np.asarray(lqr.predict(obs)[0], dtype=np.float64).reshape(1, 3)

    return Policy(name, None, act, meta={"transient_steps": len(planned), "reached": transient["reached"]})


def planned_transient(
    stage: Path | None, time_limit: float, figures: bool, steps: int = TRANSIENT_STEPS
) -> dict[str, Any]:
    """The transient from the paper's start onto the 10π orbit with thighs of
    ``TRANSIENT_THIGH_LIMIT`` (``unirider.control.transient``: minutes), and, where it reaches
    that start, its ride (the transient, then the orbit LQR) with its findings and figures."""
    import time

    from unirider.control import transient

    params = {"tau_t_max": TRANSIENT_THIGH_LIMIT}
    config = {**PAPER_START, "pedal_mode": "project", "time_limit": time_limit}
    x0, model = start_state(config, params)
    omega = 10 * math.pi
    t0 = time.perf_counter()
    tr = transient(omega, x0[:4], x0[4:], steps, model)
    out: dict[str, Any] = {
        "tau_t_max": TRANSIENT_THIGH_LIMIT,
        "steps": steps,
        "reached": tr["reached"],
        "feasible": tr["feasible"],
        "end_miss": tr["end_miss"],
        "solve_s": time.perf_counter() - t0,
    }
    if tr["reached"] == 1.0:
        ep = run_episodes(transient_policy(omega, tr, model), "paper", 1, 0, 0, 1, config, params)[0]
        out["ride"] = {**findings(ep), "pedal_mode": "project", "start": "upright"}
        if figures and stage is not None:
            seconds = FIGURE_SECONDS if ep.length_s > 2 * FIGURE_SECONDS else None
            plot_episode(ep, stage / TRANSIENT_LABEL, seconds=seconds, title=f"paper scenario, {TRANSIENT_LABEL}")
    return out


#: The folder of the planned transient's figures.
TRANSIENT_LABEL = "transient-orbit-lqr-project"


def runs(extra: Sequence[str | Policy] = ()) -> list[tuple[str, str | Policy, dict, dict]]:
    """(label, policy, config overrides, model parameters) of every run of the scenario (the pedal
    rule is the environment's ``pedal_mode``, a config field). A run whose start keeps the
    task's noise rides the first episode of the test stream."""
    out: list[tuple[str, str | Policy, dict, dict]] = []
    for pedal in ("clip", "project"):
        for name in ("split_lqr", "trim_lqr", "mpc", *extra):
            named = isinstance(name, str) and not name.endswith(".zip")
            label = f"{RUN_LABELS.get(name, name) if named else 'agent'}-{pedal}"
            out.append((label, name, {**PAPER_START, "pedal_mode": pedal}, {}))
    out.append(("mpc-free", "mpc", {**PAPER_START, "pedal_mode": "free"}, {}))
    out.append(("lqr-from-trim-project", "trim_lqr", {**PAPER_START, "start": "trim", "pedal_mode": "project"}, {}))
    # Riding is periodic: the orbit LQR on the 10π orbit, with the least thigh limit that has
    # one (ORBIT_THIGH_LIMIT), from the orbit's own start and from the paper's.
    stronger = {"tau_t_max": ORBIT_THIGH_LIMIT}
    out.append(
        (
            "orbit-lqr-from-orbit-project",
            "orbit_lqr",
            {**PAPER_START, "start": "orbit", "pedal_mode": "project"},
            stronger,
        )
    )
    out.append(("orbit-lqr-project", "orbit_lqr", {**PAPER_START, "pedal_mode": "project"}, stronger))
    # The robust ride: the paper task's own noisy orbit start (its first test episode), with the
    # task's firmer orbit LQR.
    out.append(("orbit-lqr-noisy-orbit-project", "orbit_lqr", {"start": "orbit", "pedal_mode": "project"}, stronger))
    # From the paper's own start: the planner around the orbit LQR with a horizon of three crank
    # revolutions (the longest it stays up without a planned transient) ...
    out.append(
        (
            "mpc-orbit-project",
            "mpc",
            {**PAPER_START, "pedal_mode": "project", "mpc_nominal": "orbit_lqr", "mpc_horizon": 60, "mpc_samples": 128},
            {"tau_t_max": PLANNER_THIGH_LIMIT},
        )
    )
    return out


#: The least thigh torque limit (N·m, of 150, 200, 250, 300) with a periodic orbit at 10π
#: (`python -m training.orbits`, docs/results.md).
ORBIT_THIGH_LIMIT = 250.0


#: The thigh torque limits (N·m) of the planner around the orbit LQR from the paper's start (the
#: longest it stays up) and of the transient planned from it onto the 10π orbit (the farthest
#: its continuation reaches): docs/results.md, "From the paper's own start".
PLANNER_THIGH_LIMIT = 300.0
TRANSIENT_THIGH_LIMIT = 250.0


#: The window (s) drawn of a run that lasts longer than twice it.
FIGURE_SECONDS = 1.0

#: Wheel speeds (rad/s) tried by the sweep, ascending; the paper's is 10π.
SWEEP_SPEEDS = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 10 * math.pi)


def sweep(time_limit: float = 10.0, pedal_modes: Sequence[str] = ("clip", "project", "free")) -> dict[str, Any]:
    """For each pedal rule, the planner from the paper's upright start at each wheel speed of
    :data:`SWEEP_SPEEDS` until it first falls: the highest speed it holds for ``time_limit``."""
    from unirider import Model

    r_w = Model().params["r_w"]
    result: dict[str, Any] = {}
    for pedal in pedal_modes:
        tried = []
        for omega in SWEEP_SPEEDS:
            v = omega * r_w
            config = {**PAPER_START, "pedal_mode": pedal, "speed_min": v, "speed_max": v, "time_limit": time_limit}
            ep = run_episodes(load_policy("mpc"), "paper", 1, 0, 0, 1, config)[0]
            held = bool(ep.truncated and not ep.terminated)
            tried.append({"omega": omega, "held": held, "length_s": ep.length_s, "termination": ep.termination})
            if not held:
                break
        held_speeds = [t["omega"] for t in tried if t["held"]]
        result[pedal] = {"highest_held_omega": max(held_speeds) if held_speeds else None, "tried": tried}
    return result


def run_paper(
    out: str | Path = "results/paper",
    time_limit: float = 10.0,
    extra: Sequence[str | Policy] = (),
    figures: bool = True,
    quiet: bool = False,
    with_sweep: bool = False,
    trust: bool = False,
    overwrite: bool = False,
    with_transient: bool = False,
) -> dict[str, dict[str, Any]]:
    """Every run of the scenario; writes ``paper.json``, ``paper.md`` and a folder of figures
    per run into ``out`` together (``unirider.evaluation.outputs``' rule: an earlier scenario
    there is refused unless ``overwrite``)."""
    out = Path(out)
    scenario = runs(extra)
    names = ("paper.json", "paper.md", *(label for label, *_ in scenario), *([TRANSIENT_LABEL] * with_transient))
    with staged_files(out, overwrite, names) as stage:
        results, table = run_into(stage, scenario, time_limit, figures, with_sweep, trust, with_transient)
    if not quiet:
        print(table)
    return results


def run_into(
    stage: Path,
    scenario: list,
    time_limit: float,
    figures: bool,
    with_sweep: bool,
    trust: bool,
    with_transient: bool = False,
) -> tuple[dict[str, dict[str, Any]], str]:
    results: dict[str, dict[str, Any]] = {}
    for label, spec, config, params in scenario:
        policy = load_policy(spec, trust=trust) if isinstance(spec, str) else spec
        config = {**config, "time_limit": time_limit}
        # The noiseless starts are the same on every stream; a noisy one is the test stream's first.
        seed = 0 if config.get("noise_theta_s") == 0.0 else TEST_SEED
        ep = run_episodes(policy, "paper", 1, seed, 0, 1, config, params)[0]
        f = findings(ep)
        f.update(pedal_mode=config["pedal_mode"], start=config["start"])
        if spec in ("split_lqr", "trim_lqr") and config["pedal_mode"] == "clip" and config["start"] == "upright":
            f.update(fine_phase(spec, ep.length_s))
        results[label] = f
        if figures:
            # A ride at 5 revolutions a second is a solid band over 10 s: its first second.
            seconds = FIGURE_SECONDS if ep.length_s > 2 * FIGURE_SECONDS else None
            plot_episode(ep, stage / label, seconds=seconds, title=f"paper scenario, {label}")
    table = markdown(results)
    if with_sweep:
        speeds = sweep(time_limit)
        results["mpc_sweep"] = speeds
        table += "\n\n" + sweep_markdown(speeds, time_limit)
    if with_transient:
        planned = planned_transient(stage, time_limit, figures)
        results["transient"] = planned
        table += "\n\n" + transient_markdown(planned)
    write_json(stage / "paper.json", results)
    (stage / "paper.md").write_text(table + "\n")
    return results, table


def transient_markdown(planned: dict[str, Any]) -> str:
    """What the planned transient from the paper's start reached, and its ride where it has one."""
    text = (
        f"Transient from the paper's start onto the 10π orbit ({planned['steps']} steps of 10 ms, thighs "
        f"{planned['tau_t_max']:g} N·m): reached α = {planned['reached']:.3f} of the way from the orbit's "
        f"state to the start ({planned['solve_s']:.0f} s)"
    )
    if "ride" in planned:
        text += "\n\n" + markdown({TRANSIENT_LABEL: planned["ride"]})
    return text


def sweep_markdown(speeds: dict[str, Any], time_limit: float) -> str:
    lines = [
        f"Planner from the paper's upright start: the highest wheel speed held for {time_limit:g} s",
        "",
        "| pedal rule | highest held θ̇w (rad/s) | first fall (θ̇w rad/s: time, end) |",
        "|---|---|---|",
    ]
    for pedal, r in speeds.items():
        fall = next((t for t in r["tried"] if not t["held"]), None)
        fall_text = (
            f"{fall['omega']:.1f}: {fall['length_s']:.2f} s, {fall['termination']}" if fall else "none up to 10π"
        )
        best = r["highest_held_omega"]
        lines.append(f"| {pedal} | {'none' if best is None else f'{best:.1f}'} | {fall_text} |")
    return "\n".join(lines)


def _yes(b: bool) -> str:
    return "yes" if b else "no"


def _fine(f: dict[str, Any]) -> str:
    """The 1 ms correlation of a run that has one (``fine_phase``), else nothing."""
    return f"; {f['fine_corr_mbp_w_mbp_h']:+.2f} at 1 ms, {f['fine_samples']} samples" if "fine_samples" in f else ""


def markdown(results: dict[str, dict[str, Any]]) -> str:
    lines = [
        "| run | start | pedal rule | upright? (time, end) | τt ≥ 0? (min τtL, τtR N·m) "
        "| F > 0? (min f_saddle, F eq. 32, N) | MBP_w vs MBP_h (corr) | MBP/CP crossings (per s) "
        "| abs(MBP − CP) median / 90 % (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, f in results.items():
        if label in ("mpc_sweep", "transient"):
            continue
        lines.append(
            f"| {label} | {f['start']} | {f['pedal_mode']} "
            f"| {_yes(f['upright'])} ({f['length_s']:.2f} s, {f['termination']}) "
            f"| {_yes(f['tau_t_positive'])} ({f['min_tau_tL']:.1f}, {f['min_tau_tR']:.1f}) "
            f"| {_yes(f['f_positive'])} ({f['min_f_saddle']:.0f}, {f['min_f_paper']:.0f}) "
            f"| {'opposite' if f['mbp_w_h_opposite_phase'] else 'not opposite'} "
            f"({f['corr_mbp_w_mbp_h']:+.2f}, {f['samples']} samples{_fine(f)}) "
            f"| {f['crossings']} ({f['crossings_per_s']:.1f}) "
            f"| {f['median_abs_mbp_minus_cp']:.3f} / {f['p90_abs_mbp_minus_cp']:.3f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.paper", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/paper")
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--policy", action="append", default=[], help="an extra policy (PATH.zip), repeatable")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument(
        "--sweep", action="store_true", help="also the highest wheel speed the planner holds, per pedal rule"
    )
    ap.add_argument(
        "--trust",
        action="store_true",
        help="load --policy agents whose folder has no matching manifest.json (pickles run code)",
    )
    ap.add_argument(
        "--transient",
        action="store_true",
        help="also plan the transient from the paper's start onto the 10π orbit, ridden where it reaches it (minutes)",
    )
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier scenario in --out")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    try:
        run_paper(args.out, args.time_limit, args.policy, not args.no_figures, with_sweep=args.sweep, trust=args.trust,
                  overwrite=args.overwrite, with_transient=args.transient)  # fmt: skip
    except (ValueError, OSError, ImportError) as e:
        print(f"python -m training.paper: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
