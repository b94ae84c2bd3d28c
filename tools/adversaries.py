"""Scripted policies that try to farm the reward, against the plain trim LQR.

Each adversary is the trim LQR (in the batch) plus a scripted action on all three joints:

- ``dither a``: ±a (units of τmax) alternating every control step;
- ``square f Hz``: a square wave of ±``SQUARE_AMPLITUDE`` at f Hz;
- ``random-sign``: ±``RANDOM_AMPLITUDE`` with a fresh random sign every step;
- ``bang-bang``: a relay on the quantity the crossing bonus counts, ±``RELAY_AMPLITUDE`` by the
  sign of the observed mbp − cp, which pushes the MBP back across the CP whenever it is away.

A reward that dither cannot farm pays each of them less *per step* than the plain LQR on the
episodes that both ride to the end (so falling earlier is not what makes them lose). Run:

    python -m tools.adversaries              # the table of docs/results.md (50 test episodes)
    python -m tools.adversaries --version 0  # the same under v0's reward
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from unirider._core import CONFIG_FIELDS
from unirider.evaluation.policies import Policy
from unirider.evaluation.rollouts import Episode, run_episodes
from unirider.evaluation.stats import bootstrap_means, percentile_interval
from unirider.evaluation.streams import TEST_SEED

#: Amplitudes (units of τmax) of the square waves, the random-sign dither and the relay.
SQUARE_AMPLITUDE = 0.06
RANDOM_AMPLITUDE = 0.03
RELAY_AMPLITUDE = 0.05
#: The dither amplitudes the issue asks about.
DITHER_AMPLITUDES = (0.01, 0.02, 0.05, 0.1)


def _stepper(action: Callable[[int, np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """An ``act`` that knows its control step (the roll-out calls it once per step)."""
    k = [0]

    def act(obs: np.ndarray) -> np.ndarray:
        a = action(k[0], obs)
        k[0] += 1
        return np.broadcast_to(a, (obs.shape[0], 3)).astype(np.float64)

    return act


def dither(a: float) -> Callable[[], Policy]:
    return lambda: Policy(
        f"dither {a:g}", "trim_lqr", _stepper(lambda k, obs: np.full((obs.shape[0], 1), a * (-1.0) ** k))
    )


def square(hz: float, control_period: float = 0.01) -> Callable[[], Policy]:
    half = round(0.5 / (hz * control_period))  # control steps per half period

    def action(k: int, obs: np.ndarray) -> np.ndarray:
        return np.full((obs.shape[0], 1), SQUARE_AMPLITUDE * (1.0 if (k // half) % 2 == 0 else -1.0))

    return lambda: Policy(f"square {hz:g} Hz", "trim_lqr", _stepper(action))


def random_sign(seed: int = 0) -> Callable[[], Policy]:
    def make() -> Policy:
        rng = np.random.default_rng(seed)
        return Policy(
            "random-sign",
            "trim_lqr",
            _stepper(lambda k, obs: RANDOM_AMPLITUDE * rng.choice([-1.0, 1.0], size=(obs.shape[0], 1))),
        )

    return make


def bang_bang(observation_names: list[str]) -> Callable[[], Policy]:
    i = observation_names.index("mbp_minus_cp")
    return lambda: Policy(
        "bang-bang", "trim_lqr", _stepper(lambda k, obs: RELAY_AMPLITUDE * np.sign(obs[:, i : i + 1]))
    )


def adversaries(observation_names: list[str]) -> list[Callable[[], Policy]]:
    return [
        *(dither(a) for a in DITHER_AMPLITUDES),
        square(12.5),
        square(25.0),
        random_sign(),
        bang_bang(observation_names),
    ]


def plain_lqr() -> Policy:
    return Policy("trim LQR", "trim_lqr", lambda obs: np.zeros((obs.shape[0], 3)))


@dataclass
class Duel:
    """An adversary against the plain LQR on the episodes both ride to the end."""

    name: str
    survival: float
    both: int
    #: Mean over those episodes of (adversary − LQR) reward per step, with its bootstrap interval.
    per_step_gain: float
    gain_ci: tuple[float, float]
    lqr_per_step: float
    crossings_per_s: float
    paid_per_s: float

    @property
    def loses(self) -> bool:
        return self.both > 0 and self.per_step_gain < 0.0


def per_step(ep: Episode) -> float:
    return float(ep.rewards.sum() / ep.steps)


def duel(lqr: list[Episode], adv: list[Episode], name: str) -> Duel:
    both = [k for k, (a, b) in enumerate(zip(lqr, adv, strict=True)) if a.truncated and b.truncated]
    gains = np.array([per_step(adv[k]) - per_step(lqr[k]) for k in both])
    ci = percentile_interval(bootstrap_means(gains))[:, 0] if len(both) > 1 else np.array([np.nan, np.nan])
    seconds = sum(ep.length_s for ep in adv)
    return Duel(
        name=name,
        survival=float(np.mean([ep.truncated for ep in adv])),
        both=len(both),
        per_step_gain=float(gains.mean()) if len(both) else float("nan"),
        gain_ci=(float(ci[0]), float(ci[1])),
        lqr_per_step=float(np.mean([per_step(lqr[k]) for k in both])) if both else float("nan"),
        crossings_per_s=sum(ep.stats.get("crossings", 0.0) for ep in adv) / seconds,
        paid_per_s=sum(ep.stats.get("paid_crossings", 0.0) for ep in adv) / seconds,
    )


def play(
    config: dict | None = None, episodes: int = 50, seed: int = TEST_SEED, num_threads: int = 2
) -> tuple[list[Duel], Duel]:
    """Every adversary against the plain trim LQR on ``episodes`` test episodes of ``ride``
    under ``config``. Returns the duels and the LQR's own row (gain 0)."""
    from unirider.env import make_batch

    names = list(make_batch(1, "ride", config=config, controller="trim_lqr").observation_names)

    def run(p: Policy) -> list[Episode]:
        return run_episodes(p, "ride", episodes, seed, num_threads=num_threads, config=config)

    lqr = run(plain_lqr())
    duels = [duel(lqr, run(make()), make().name) for make in adversaries(names)]
    return duels, duel(lqr, lqr, "trim LQR")


def table(duels: list[Duel], own: Duel) -> str:
    rows = [
        "| policy | survival | both ride | reward per step − LQR's [95 % CI] | crossings / s | paid / s |",
        "|---|---|---|---|---|---|",
        f"| {own.name} (reward per step {own.lqr_per_step:.4f}) | {own.survival:.0%} | – | 0 | "
        f"{own.crossings_per_s:.1f} | {own.paid_per_s:.2f} |",
    ]
    for d in duels:
        rows.append(
            f"| {d.name} | {d.survival:.0%} | {d.both} | {d.per_step_gain:+.4f} [{d.gain_ci[0]:+.4f}, "
            f"{d.gain_ci[1]:+.4f}] | {d.crossings_per_s:.1f} | {d.paid_per_s:.2f} |"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--version", type=int, default=None, help="the env version whose reward to use (default: latest)")
    actuators = next(f["names"] for f in CONFIG_FIELDS if f["name"] == "actuator")
    ap.add_argument("--actuator", choices=actuators, default=None)
    args = ap.parse_args(argv)
    from unirider.env import version_config

    config = dict(version_config(args.version))
    if args.actuator:
        config["actuator"] = args.actuator
    duels, own = play(config, args.episodes)
    print(table(duels, own))
    return 0 if all(d.loses for d in duels) else 1


if __name__ == "__main__":
    raise SystemExit(main())
