"""Writes the tables of docs/environment.md that the core declares, from the schema the
binding exports (``unirider._core.INFO_FIELDS``, ``EPISODE_FIELDS``), so the reference cannot
drift from the code: ``python -m tools.doc_tables`` rewrites them, ``--check`` only says
whether they are current (tests/test_docs.py runs the check).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from unirider import _core

DOC = Path(__file__).resolve().parents[1] / "docs" / "environment.md"

#: Marker name in the doc → the field table it holds.
TABLES = {"info-fields": _core.INFO_FIELDS, "episode-fields": _core.EPISODE_FIELDS}


def table(fields: Sequence[dict]) -> str:
    rows = ["| name | dtype | unit | meaning |", "|---|---|---|---|"]
    rows += [f"| `{f['name']}` | {f['dtype']} | {f['unit']} | {f['doc']} |" for f in fields]
    return "\n".join(rows)


def render(text: str) -> str:
    """The doc with every generated table replaced by the schema's."""
    for marker, fields in TABLES.items():
        pattern = re.compile(rf"(<!-- {marker}:begin -->\n)(?:.*?\n)?(<!-- {marker}:end -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"{DOC}: no <!-- {marker}:begin/end --> markers")
        text = pattern.sub(lambda m: m.group(1) + table(fields) + "\n" + m.group(2), text)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.doc_tables", description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a table is out of date, write nothing")
    args = ap.parse_args(argv)
    text = DOC.read_text(encoding="utf-8")
    new = render(text)
    if args.check:
        if new != text:
            print(f"{DOC} is out of date: run python -m tools.doc_tables", file=sys.stderr)
            return 1
        return 0
    if new != text:
        fd, tmp = tempfile.mkstemp(dir=DOC.parent, prefix=".environment.md.")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(new)
        os.replace(tmp, DOC)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
