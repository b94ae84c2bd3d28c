"""``python -m training.rllib``: the same command as ``python -m unirider.rllib`` (PPO with Ray
RLlib, on one machine or a Ray cluster; the code lives in the installed package)."""

from __future__ import annotations

from typing import Sequence

from unirider.rllib import *  # noqa: F403 - the package's names, for scripts that import them from here
from unirider.rllib import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    return _main(argv, prog="python -m training.rllib")


if __name__ == "__main__":
    raise SystemExit(main())
