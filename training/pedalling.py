"""How each policy pedals, held against cycling biomechanics: at every ``cruise`` speed and at
the paper's 10π rad/s, the crank torque each foot delivers over a revolution, the share of the
positive work done in the downstroke and the index of force effectiveness
(``unirider.evaluation.pedalling``).

    python -m training.pedalling --out results/pedalling [--policy agent:ppo-cruise] [--episodes 10]

Every policy rides ``--episodes`` test episodes at each speed from the speed's periodic orbit
(``start = "orbit"``, cruise's start, with its noise): the cruise grid's speeds on the default
body, and 10π as the ``paper`` task with the thigh limit of the paper's orbit
(``ORBIT_THIGH_LIMIT``, 250 N·m). Writes ``pedalling.json`` (per speed and policy: survival,
the measures' means with 95 % bootstrap intervals over the episodes that pedalled a whole
revolution, the mean crank torque per 10° of crank angle), ``pedalling.md`` and one figure per
speed, ``crank_torque_<omega>.png``: crank torque against the foot's crank angle (0° = top dead
centre), each policy, the downstroke shaded.

References (no study of pedal forces on a unicycle is known; these are cycling's): elite
cyclists do 96–99 % of their positive work in the downstroke, with negative upstroke torque at
low workloads (Kautz et al. 1991, Int. J. Sport Biomech. 7:29–53); the index of force
effectiveness at 90 rpm is about 48 % in trained cyclists and 32 % in novices, and falls with
cadence (Bini et al. 2013, J. Sci. Cycling 2(1):11–24; Front. Sports Act. Living 2022,
doi 10.3389/fspor.2022.958827).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import unirider
from unirider.evaluation.agents import load_policy
from unirider.evaluation.metrics import episode_metrics
from unirider.evaluation.outputs import staged_files, write_json, write_text
from unirider.evaluation.pedalling import whole_revolutions
from unirider.evaluation.policies import Policy
from unirider.evaluation.rollouts import Episode, run_episodes
from unirider.evaluation.stats import bootstrap_means, percentile_interval, wilson
from unirider.evaluation.streams import TEST_SEED

from training.paper import ORBIT_THIGH_LIMIT

#: The policies measured unless ``--policy`` names others.
DEFAULT_POLICIES = ("trim_lqr", "orbit_lqr", "mpc")
#: The cruise grid's ground speeds (m/s) on the default body; the paper's is 10π rad/s.
CRUISE_SPEEDS = (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)
PAPER_OMEGA = 10 * math.pi
#: Crank-angle bins of the torque profile (degrees).
BIN_DEG = 10
#: Cycling's references: (low, high) share of the positive work in the downstroke (Kautz et al.
#: 1991) and the index of effectiveness of novices and of trained cyclists at 90 rpm (Bini 2013).
DOWNSTROKE_REFERENCE = (0.96, 0.99)
EFFECTIVENESS_REFERENCE = (0.32, 0.48)
MEASURES = ("downstroke_work_frac", "force_effectiveness", "crank_work_J")


def speed_runs() -> list[tuple[float, str, dict[str, Any], dict[str, float]]]:
    """(ω rad/s, task, config overrides, parameters) of every speed measured."""
    r_w = unirider.Model().params["r_w"]
    runs = [(v / r_w, "cruise", {"speed_min": v, "speed_max": v}, {}) for v in CRUISE_SPEEDS]
    v = PAPER_OMEGA * r_w
    runs.append(
        (
            PAPER_OMEGA,
            "paper",
            {"start": "orbit", "mpc_nominal": "orbit_lqr", "speed_min": v, "speed_max": v},
            {"tau_t_max": ORBIT_THIGH_LIMIT},
        )
    )
    return runs


def torque_profile(episodes: Sequence[Episode]) -> list[float]:
    """The mean crank torque of a foot (both feet pooled, each at its own crank angle) per
    ``BIN_DEG`` of crank angle over every episode's whole revolutions; NaN in an empty bin."""
    bins = 360 // BIN_DEG
    total, count = np.zeros(bins), np.zeros(bins)
    for ep in episodes:
        _, rows = whole_revolutions(ep.states[:, 0])
        theta = ep.states[:rows, 0]
        for k, name in enumerate(("crank_torque_L", "crank_torque_R")):
            angle = np.degrees(np.mod(theta + k * math.pi, 2 * math.pi))
            b = np.minimum((angle // BIN_DEG).astype(int), bins - 1)
            np.add.at(total, b, ep.col(name)[:rows])
            np.add.at(count, b, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (total / count).tolist()


def measure(policy: Policy, task: str, config: dict, params: dict, episodes: int, time_limit: float) -> dict:
    """One policy at one speed: survival, the pedalling measures with intervals, the profile."""
    eps = run_episodes(policy, task, episodes, TEST_SEED, 0, 2, {**config, "time_limit": time_limit}, params)
    model = unirider.Model(params or None)
    rows = [episode_metrics(model, ep) for ep in eps]
    survived = sum(r["survived"] for r in rows)
    values = np.array([[r[k] for k in MEASURES] for r in rows], np.float64)
    bounds = percentile_interval(bootstrap_means(values))
    out: dict[str, Any] = {
        "episodes": episodes,
        "survival_rate": survived / episodes,
        "survival_ci95": list(wilson(survived, episodes)),
        "pedalled": int(np.isfinite(values[:, 0]).sum()),
    }
    for j, key in enumerate(MEASURES):
        finite = values[np.isfinite(values[:, j]), j]
        out[key] = float(finite.mean()) if len(finite) else float("nan")
        out[f"{key}_ci95"] = bounds[:, j].tolist()
    out["torque_profile"] = torque_profile(eps)
    return out


def figure(path: Path, omega: float, results: dict[str, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.axvspan(0, 180, color="0.9", label="downstroke (cyclists: 96–99 % of the work)")
    centres = np.arange(BIN_DEG / 2, 360, BIN_DEG)
    for name, r in results.items():
        survived = f"{100 * r['survival_rate']:.0f} % survived"
        ax.plot(centres, r["torque_profile"], marker=".", label=f"{name} ({survived})")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlim(0, 360)
    ax.set_xticks(range(0, 361, 45))
    ax.set_xlabel("crank angle of the foot (°, 0 = top dead centre)")
    ax.set_ylabel("crank torque of the foot (N·m)")
    ax.set_title(f"Crank torque over a revolution at θ̇w = {omega:.1f} rad/s")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cell(r: dict, key: str, scale: float = 100.0) -> str:
    if not math.isfinite(r[key]):
        return "–"
    lo, hi = r[f"{key}_ci95"]
    return f"{scale * r[key]:.0f} [{scale * lo:.0f}, {scale * hi:.0f}]"


def markdown(results: dict[str, dict[str, dict]]) -> str:
    lines = [
        "| θ̇w (rad/s) | policy | survived | whole revolutions in | downstroke share of positive work (%) "
        "| index of effectiveness (%) |",
        "|---|---|---|---|---|---|",
    ]
    for omega, by_policy in results.items():
        for name, r in by_policy.items():
            lo, hi = r["survival_ci95"]
            lines.append(
                f"| {float(omega):.1f} | {name} | {100 * r['survival_rate']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] "
                f"| {r['pedalled']} / {r['episodes']} | {_cell(r, 'downstroke_work_frac')} "
                f"| {_cell(r, 'force_effectiveness')} |"
            )
    ref_down = "–".join(f"{100 * v:.0f}" for v in DOWNSTROKE_REFERENCE)
    ref_ie = ", ".join(f"{100 * v:.0f}" for v in EFFECTIVENESS_REFERENCE)
    lines += [
        "",
        f"Cycling's references: {ref_down} % of the work in the downstroke (elite cyclists, Kautz et al. 1991); "
        f"index of effectiveness {ref_ie} % (novices, trained cyclists at 90 rpm; Bini et al. 2013).",
    ]
    return "\n".join(lines)


def run_pedalling(
    out: str | Path,
    policies: Sequence[str],
    episodes: int,
    time_limit: float,
    overwrite: bool = False,
    trust: bool = False,
) -> dict[str, dict[str, dict]]:
    """Every policy at every speed; writes the study's files into ``out`` together (an earlier
    study there is refused unless ``overwrite``). Every policy loads before anything runs."""
    loaded = {name: load_policy(name, trust=trust) for name in policies}
    runs = speed_runs()
    figures = [f"crank_torque_{omega:.1f}.png" for omega, *_ in runs]
    results: dict[str, dict[str, dict]] = {}
    with staged_files(Path(out), overwrite, ("pedalling.json", "pedalling.md", *figures)) as stage:
        for (omega, task, config, params), fig_name in zip(runs, figures, strict=True):
            by_policy = {}
            for name, policy in loaded.items():
                print(f"θ̇w = {omega:.1f} rad/s · {name}", file=sys.stderr, flush=True)
                by_policy[name] = measure(policy, task, config, params, episodes, time_limit)
            results[f"{omega:.4f}"] = by_policy
            figure(stage / fig_name, omega, by_policy)
        write_json(stage / "pedalling.json", results)
        write_text(stage / "pedalling.md", markdown(results) + "\n")
    print(markdown(results))
    return results


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.pedalling", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="folder for pedalling.json, pedalling.md and the figures")
    ap.add_argument("--policy", action="append", help=f"a policy to measure (repeatable; default {DEFAULT_POLICIES})")
    ap.add_argument("--episodes", type=int, default=10, help="test episodes per policy and speed (default 10)")
    ap.add_argument("--time-limit", type=float, default=5.0, help="seconds per episode (default 5)")
    ap.add_argument(
        "--trust",
        action="store_true",
        help="load --policy agents whose folder has no matching manifest.json (pickles run code)",
    )
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier study in --out")
    args = ap.parse_args(argv)
    if args.episodes < 1 or not (0 < args.time_limit <= 60):
        ap.error("--episodes must be >= 1 and --time-limit in (0, 60] s")
    with contextlib.suppress(ImportError):  # agents run on torch, the baselines do not
        import torch

        torch.set_num_threads(1)
    try:
        run_pedalling(args.out, args.policy or DEFAULT_POLICIES, args.episodes, args.time_limit, args.overwrite,
                      args.trust)  # fmt: skip
    except (ValueError, OSError, ImportError) as e:
        print(f"python -m training.pedalling: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
