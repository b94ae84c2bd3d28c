"""``python -m training.compare``: the same command as ``python -m unirider.compare`` (the code lives in
the installed package, ``unirider.compare``; this name is kept for the commands written before)."""

from __future__ import annotations

from typing import Sequence

from unirider.compare import *  # noqa: F403 - the package's names, for scripts that import them from here
from unirider.compare import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    return _main(argv, prog="python -m training.compare")


if __name__ == "__main__":
    raise SystemExit(main())
