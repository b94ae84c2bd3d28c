"""Ride the test episodes the shipped ceiling says no reference rides, one by one, with one
reference: which it rides, what pushed it, and what each cost.

    python -m tools.ceiling_unridden --task push --reference mpc_clairvoyant
    python -m tools.ceiling_unridden --task track --reference mpc_long --only 11,12,13

The episodes are those of ``ceiling.json`` (``unirider.evaluation.ceiling.SHIPPED``) whose
``survivable`` bit is 0, on the table's stream and held-out configuration; each is run alone
(``run_episodes(..., first=i)``: an episode's draws depend on its index only). Per episode it
prints the success as the suite counts it (``ceiling.SUCCESS``), the rider's mass (the body's
parameters), the pushes felt before the end (start s, impulse N·s) and the wall time.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np
import unirider
from unirider.evaluation import ceiling
from unirider.evaluation.agents import load_policy
from unirider.evaluation.metrics import episode_metrics
from unirider.evaluation.rollouts import Episode, run_episodes


def pushes(ep: Episode) -> list[tuple[float, float]]:
    """(start s, impulse N·s) of every push held over the episode's steps."""
    force = ep.col("push_force")[1:]
    out, k = [], 0
    while k < len(force):
        j = k + 1
        while j < len(force) and force[j] == force[k]:
            j += 1
        if force[k] != 0.0:
            out.append((round(k * ep.control_period, 2), round(float(force[k]) * (j - k) * ep.control_period, 1)))
        k = j
    return out


def rider_mass(params: dict[str, float]) -> float:
    """The rider's mass (kg): head and trunk, and both legs."""
    return params["m_h"] + params["m_b"] + 2 * (params["m_t"] + params["m_c"] + params["m_p"])


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.ceiling_unridden", description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True, choices=ceiling.SUITE_TASKS)
    ap.add_argument("--reference", required=True, choices=list(ceiling.REFERENCES))
    ap.add_argument("--only", default=None, help="comma-separated episode indices instead of every unridden one")
    args = ap.parse_args(argv)
    table = ceiling.shipped()
    entry = table["tasks"][args.task]
    unridden = [i for i, c in enumerate(entry["survivable"]) if c == "0"]
    todo = [int(i) for i in args.only.split(",")] if args.only else unridden
    baseline, extra = ceiling.REFERENCES[args.reference]
    policy, config = load_policy(baseline), {**entry["config"], **extra}
    model, column = unirider.Model(), ceiling.success_column(args.task)
    print(f"{args.task} · {args.reference}: {len(todo)} of the {len(unridden)} unridden episodes", flush=True)
    ridden, walls = [], []
    for i in todo:
        start = time.perf_counter()
        ep = run_episodes(policy, args.task, 1, table["seed"], i, 2, config)[0]
        walls.append(time.perf_counter() - start)
        ok = bool(episode_metrics(model, ep)[column])
        ridden += [i] if ok else []
        mass = f"{rider_mass(ep.params):.0f} kg" if ep.params else "default body"
        print(f"episode {i}: {column} {ok}, end {ep.steps * ep.control_period:.2f} s, {mass}, "
              f"pushes {pushes(ep)}, {walls[-1]:.1f} s", flush=True)  # fmt: skip
    print(f"ridden {ridden}: {len(ridden)} of {len(todo)}; wall time per episode median {np.median(walls):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
