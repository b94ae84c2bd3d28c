"""The episodes everything is measured on: seeds and their three disjoint streams, and the
command-line arguments that choose them.

Episodes are identified by (seed, index): episode i is rider i of a batch reset with the
seed ``seed + i`` (rider i draws its random numbers from (seed + i, i) only, whatever the batch
size or thread count), so every policy sees the same starts.

Three disjoint streams of episodes
----------------------------------

- *training*: the riders of an SB3 training run's VecEnv. SB3 seeds them once, rider i with
  ``t + i`` for the run's seed ``t`` (below ``TRAINING_SEED_LIMIT = 2**32``, as SB3's own
  random seeds), and autoresets never reseed: each rider's later episodes continue its
  generator. Its (seed, index) pairs so have seed < 2**32 + num_envs.
- *validation* (``VALIDATION_SEED = 2**63``): the training's evaluation callback, which picks
  ``best_model.zip``.
- *test* (``TEST_SEED = 2**63 + 2**62``): the default of ``python -m unirider.evaluation``, of
  the figures and of every table in the docs.

Why they never meet. The core seeds rider i of seed s from (s, i) alone. (1) As pairs, the
streams are disjoint: training seeds lie below 2**32 + num_envs, validation's in
[2**63, 2**63 + 2**62) and test's in [2**63 + 2**62, 2**64) for their first
``STREAM_EPISODES = 2**62`` episodes (``check_episodes`` refuses more), and unseeded Gymnasium
resets draw seeds below 2**63. (2) The core seeds xoshiro256++ from the key
``splitmix64(s ^ splitmix64(i))``, injectively (splitmix64's output function is a bijection),
so two riders start alike only if their ``s ^ splitmix64(i)`` are equal: never for equal indices
(then the seeds differ), and for different indices only by a 64-bit coincidence, which
``tests/test_comparison.py`` rules out exhaustively for the first 10 000 episodes of each
stream against each other and against every training rider (any seed < 2**32, up to 1024
riders). (3) A training rider's later episodes
are further along the xoshiro256++ stream started at its key (period 2**256 − 1): they start
where a validation or test episode does only if that stream passes through another key's
256-bit starting state, a chance of about 2**-200 for a billion training steps.

The tables before issue 12 used seed 20240501 (``--seed 20240501`` reproduces them), the seed
the evaluation callback then also used.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from unirider.env import SEED_LIMIT  # reset seeds are below SEED_LIMIT = 2**64

#: Training runs' seeds are below this (SB3 seeds riders ``seed + i``, numpy's seeds < 2**32).
TRAINING_SEED_LIMIT = 2**32
#: The evaluation callback's episodes (``best_model.zip`` is chosen on them).
VALIDATION_SEED = 2**63
#: The reported episodes: the evaluation's default, the figures' and the docs'.
TEST_SEED = 2**63 + 2**62
#: The named streams of ``--stream``.
STREAMS = {"test": TEST_SEED, "validation": VALIDATION_SEED}
#: Episodes per named stream: episode 2**62 of validation would be test's episode 0's seed.
STREAM_EPISODES = 2**62


def episode_seeds(seed: int, first: int, n: int) -> list[int]:
    """The reset seed of episodes first … first + n − 1 (episode i: seed + i, rider index i)."""
    return [seed + first + i for i in range(n)]


def stream_name(seed: int) -> str | None:
    """The name of the stream whose base seed is ``seed`` (None for any other seed)."""
    return next((name for name, base in STREAMS.items() if base == seed), None)


def check_episodes(seed: int, first: int, n: int) -> None:
    """Refuses episodes ``first … first + n − 1`` of ``seed`` that do not exist (a negative
    index, a reset seed past 2**64) or that run past their stream into the next one."""
    if first < 0 or n < 1:
        raise ValueError(f"episodes need first >= 0 and a count >= 1 (got first {first}, count {n})")
    name = stream_name(seed)
    if name is not None and first + n > STREAM_EPISODES:
        raise ValueError(
            f"the {name} stream has {STREAM_EPISODES} episodes (2**62): episodes {first}…{first + n - 1} run past it"
        )
    if not 0 <= seed or seed + first + n - 1 >= SEED_LIMIT:
        raise ValueError(f"seed {seed} + episode {first + n - 1} is not a 64-bit seed (0 … 2**64 - 1)")


def episode_span(seed: int, first: int, n: int) -> str:
    """``100 episodes (0–99) of the test stream (seed …)``."""
    stream = stream_name(seed)
    where = f"the {stream} stream (seed {seed})" if stream else f"seed {seed}"
    return f"{n} episode{'s' if n != 1 else ''} ({first}–{first + n - 1}) of {where}"


# --------------------------------------------------------------------------------------------
# Command-line arguments
# --------------------------------------------------------------------------------------------


def int_at_least(bound: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``bound``, with a message naming the value and the bound."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {bound}, got {text!r}") from None
        if value < bound:
            raise argparse.ArgumentTypeError(f"must be >= {bound}, got {value}")
        return value

    parse.__name__ = f"integer >= {bound}"
    return parse


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi], with a message naming the value and the bounds."""

    def parse(text: str) -> int:
        value = int_at_least(lo)(text)
        if value > hi:
            raise argparse.ArgumentTypeError(f"must be <= {hi}, got {value}")
        return value

    parse.__name__ = f"integer in [{lo}, {hi}]"
    return parse


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


positive_float.__name__ = "number > 0"


def seed_type(text: str) -> int:
    """An argparse type: a 64-bit seed, 0 … 2**64 − 1."""
    value = int_at_least(0)(text)
    if value >= SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be < 2**64, got {value}")
    return value


seed_type.__name__ = "seed"


def add_stream_args(ap: argparse.ArgumentParser) -> None:
    """``--stream test|validation`` (default test) and ``--seed`` (any seed, overrides it)."""
    ap.add_argument(
        "--stream",
        choices=list(STREAMS),
        default="test",
        help="the episodes: test (the reported ones, default) or validation (the training callback's)",
    )
    ap.add_argument("--seed", type=seed_type, default=None, help="an explicit base seed instead of --stream's")


def chosen_seed(args: argparse.Namespace) -> int:
    """The base seed of ``add_stream_args``' flags: ``--seed`` if given, else the stream's."""
    return args.seed if args.seed is not None else STREAMS[args.stream]
