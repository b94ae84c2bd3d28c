"""``python -m training.compare``: the same command as ``python -m unirider.evaluation.compare`` (the code lives in
the installed package, ``unirider.evaluation.compare``; this name is kept for the commands written before)."""

from __future__ import annotations

from typing import Sequence

from unirider.evaluation.compare import *  # noqa: F403 - the package's names, for scripts that import them from here
from unirider.evaluation.compare import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    return _main(argv, prog="python -m training.compare")


if __name__ == "__main__":
    raise SystemExit(main())
