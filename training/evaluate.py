"""``python -m training.evaluate``: the same command as ``python -m unirider.evaluation`` (the code lives in
the installed package, ``unirider.evaluation``; this name is kept for the commands written before)."""

from __future__ import annotations

from typing import Sequence

from unirider.evaluation.cli import *  # noqa: F403 - the package's names, for scripts that import them from here
from unirider.evaluation.cli import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    return _main(argv, prog="python -m training.evaluate")


if __name__ == "__main__":
    raise SystemExit(main())
