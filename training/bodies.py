"""``python -m training.bodies``: the same command as ``python -m unirider.evaluation.bodies`` (the code lives in
the installed package, ``unirider.evaluation.bodies``)."""

from __future__ import annotations

from typing import Sequence

from unirider.evaluation.bodies import *  # noqa: F403 - the package's names, for scripts that import them from here
from unirider.evaluation.bodies import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    return _main(argv, prog="python -m training.bodies")


if __name__ == "__main__":
    raise SystemExit(main())
