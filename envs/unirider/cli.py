"""What the command lines share: argument types that name the bad value, the choice of episode
stream, and the progress bar."""

from __future__ import annotations

import argparse
import importlib.util
from typing import Any, Callable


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


def add_stream_args(ap: argparse.ArgumentParser) -> None:
    """``--stream test|validation`` (default test) and ``--seed`` (any seed, overrides it)."""
    from unirider.rollouts import STREAMS

    ap.add_argument("--stream", choices=list(STREAMS), default="test",
                    help="the episodes: test (the reported ones, default) or validation (the training callback's)")  # fmt: skip
    ap.add_argument("--seed", type=seed_type, default=None, help="an explicit base seed instead of --stream's")


def seed_type(text: str) -> int:
    """An argparse type: a 64-bit seed, 0 … 2**64 − 1."""
    value = int_at_least(0)(text)
    if value >= 2**64:
        raise argparse.ArgumentTypeError(f"must be < 2**64, got {value}")
    return value


seed_type.__name__ = "seed"


def chosen_seed(args: argparse.Namespace) -> int:
    """The base seed of ``add_stream_args``' flags: ``--seed`` if given, else the stream's."""
    from unirider.rollouts import STREAMS

    return args.seed if args.seed is not None else STREAMS[args.stream]


def progress_bar(desc: str, enabled: bool = True) -> Any:
    """A bar of control steps; ``rollouts.run_episodes`` sets its total (the batch's ``max_steps``;
    ``episode_chunks``: all its chunks')."""
    from tqdm.auto import tqdm

    return tqdm(total=None, desc=desc, unit="step", disable=not enabled, leave=False)


def limit_torch_threads() -> None:
    """One torch thread for the agents' forward passes (the batch has its own threads), when
    torch is installed at all: the LQR baselines need none of it."""
    if importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(1)
