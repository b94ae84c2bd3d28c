"""Writes the tables of docs/environment.md that the core declares, from the schema the
binding exports (``unirider._core.INFO_FIELDS``, ``EPISODE_FIELDS``), docs/config.md from the
configuration's declaration (``CONFIG_FIELDS``) and the stub's ``Config`` from it too, so the
reference cannot drift from the code: ``python -m tools.doc_tables`` rewrites them,
``--check`` only says whether they are current (tests/test_docs.py runs the check).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from unirider import _core
from unirider.evaluation.outputs import write_text

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "environment.md"
CONFIG_DOC = ROOT / "docs" / "config.md"
STUB = ROOT / "envs" / "unirider" / "_core.pyi"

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
        body = table(fields)
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def _value(v: object) -> str:
    return "null" if v is None else f"`{json.dumps(v)}`"


def _default(defaults: dict) -> str:
    """The ride preset's default, and where another task's differs."""
    text = _value(defaults["ride"])
    others = [
        f"{task}: {_value(v) if not isinstance(v, float) else f'{v:.6g}'}"
        for task, v in defaults.items()
        if task != "ride" and v != defaults["ride"]
    ]
    return text + (f" ({', '.join(others)})" if others else "")


#: Every rule that ties fields together (``EnvConfig::validate`` and the batch's checks in
#: ``rust/unirider/src/env``), checked after each field's own bound: (the rule, a task and
#: config that break it, words its refusal names). ``tests/test_docs.py`` builds each example
#: and checks that it is refused with a message naming those words.
CROSS_FIELD_RULES: tuple[tuple[str, str, dict, tuple[str, ...]], ...] = (
    ("`control_period` is a whole multiple of `physics_dt`, at most 10000 of them",
     "ride", {"control_period": 0.011}, ("control_period", "physics_dt")),
    ("`crossing_window` is at least `control_period` (a step pays at most one crossing)",
     "ride", {"crossing_window": 0.005, "control_period": 0.01}, ("crossing_window", "control_period")),
    ("`speed_min` <= `speed_max`", "ride", {"speed_min": 1.0, "speed_max": 0.5}, ("speed_min", "speed_max")),
    ("where `speed_min` < `speed_max`: `speed_step` > 0, a whole fraction of `speed_max` − `speed_min` (the grid "
     "reaches `speed_max`), at most 1000 steps",
     "ride", {"speed_step": 0.3}, ("speed_step", "speed_max")),
    ("a `speed_profile` other than `\"none\"` needs `speed_min` < `speed_max` (a grid of one speed never changes)",
     "track", {"speed_min": 1.0, "speed_max": 1.0}, ("speed_profile", "speed_min")),
    ("`controller` `\"trim_lqr\"`, `\"mpc\"` and `\"orbit_lqr\"` run at `control_period` 0.01 s (their gains "
     "are designed for it)",
     "ride", {"controller": "trim_lqr", "control_period": 0.02}, ("trim_lqr", "control_period")),
    ("with `controller` `\"mpc\"`: `mpc_horizon` at least the planner's 4 knots",
     "ride", {"controller": "mpc", "mpc_horizon": 2}, ("knots", "horizon")),
    ("`push_impulse_min` <= `push_impulse_max`",
     "ride", {"push_impulse_min": 5.0, "push_impulse_max": 2.0}, ("push_impulse_min", "push_impulse_max")),
    ("with pushes (`push_impulse_max` > 0): `push_duration` a whole multiple of `control_period`",
     "push", {"push_duration": 0.015}, ("push_duration", "control_period")),
    ("with pushes: `push_interval` 0 (one push) or at least 2 · `push_duration`",
     "push", {"push_interval": 0.15}, ("push_interval", "push_duration")),
    ("with pushes: `push_start` before `time_limit` (else no episode is pushed)",
     "push", {"time_limit": 0.5}, ("push_start", "time_limit")),
    ("`observe_body` needs `bodies`", "ride", {"observe_body": True}, ("observe_body", "bodies")),
    ("with `bodies`: at most 10000 trim tables, bodies × grid speeds",
     "ride", {"bodies": {"height": [1.15, 2.1], "mass": [20, 150], "height_step": 0.05, "mass_step": 2},
              "speed_step": 0.05}, ("trim tables",)),
)  # fmt: skip


def config_doc() -> str:
    """docs/config.md: one row per field of ``CONFIG_FIELDS``, then the rules between fields."""
    rows = [
        "# Configuration",
        "",
        "Every field of `config` (`gymnasium.make(..., config={...})`, `Batch(config=...)`), from",
        "the one declaration in `rust/unirider/src/env/task.rs` (`unirider._core.CONFIG_FIELDS`).",
        "Defaults are the `ride` preset's, with the other tasks' where they differ (`paper`: for",
        "the default model). A value of the wrong type (a boolean for a number, a float for an",
        "integer), NaN, infinity or a value outside its bound is refused with a `ValueError` naming",
        "the field and the value. The rules that tie fields together are checked after, each only",
        "where it applies (a config without pushes is never refused for a push field): see",
        "[Rules between fields](#rules-between-fields).",
        "Generated by `python -m tools.doc_tables`; do not edit by hand.",
        "",
        "| field | type | default | bound | unit | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for f in _core.CONFIG_FIELDS:
        kind = f["type"] if not f["names"] else " \\| ".join(f"`{json.dumps(n)}`" for n in f["names"])
        if f["names"] and f["type"].endswith("or null"):
            kind += " \\| null"
        rows.append(
            f"| `{f['name']}` | {kind} | {_default(f['default'])} | {f['bound'] or '–'} | {f['unit']} | "
            f"{f['doc'].replace('|', chr(92) + '|')} |"
        )
    rows += ["", "## Rules between fields", "", "Each is refused with a `ValueError` naming the fields and values:", ""]
    rows += [
        f"- {rule};" if k + 1 < len(CROSS_FIELD_RULES) else f"- {rule}."
        for k, (rule, *_) in enumerate(CROSS_FIELD_RULES)
    ]
    return "\n".join(rows) + "\n"


def stub_config() -> str:
    """The stub's ``Config`` TypedDict: one key per field, its Python type."""
    types = {"float": "float", "int": "int", "bool": "bool", "mapping or null": "dict[str, Any] | None"}
    lines = [
        "class _Config(TypedDict, total=False):",
        '    """The ``config`` overrides (docs/config.md), generated from ``CONFIG_FIELDS``."""',
        "",
    ]
    for f in _core.CONFIG_FIELDS:
        if f["names"]:
            kind = "Literal[" + ", ".join(json.dumps(n) for n in f["names"]) + "]"
            kind += " | None" if f["type"].endswith("or null") else ""
        else:
            kind = types[f["type"]]
        lines.append(f"    {f['name']}: {kind}")
    return "\n".join(lines)


def render_stub(text: str) -> str:
    pattern = re.compile(r"(# <config:begin>[^\n]*\n)(?:.*?\n)?(# <config:end>)", re.S)
    if not pattern.search(text):
        raise ValueError(f"{STUB}: no # <config:begin/end> markers")
    # A blank line closes the class body before the end marker, as ruff format writes it.
    return pattern.sub(lambda m: m.group(1) + stub_config() + "\n\n" + m.group(2), text)


def _write(path: Path, new: str) -> None:
    write_text(path, new)  # a temporary file and a rename, with the umask's permissions (mkstemp's are 0600)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.doc_tables", description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a table is out of date, write nothing")
    args = ap.parse_args(argv)
    outputs = []
    for path, make in ((DOC, render), (CONFIG_DOC, lambda _: config_doc()), (STUB, render_stub)):
        text = path.read_text(encoding="utf-8") if path.exists() else ""
        outputs.append((path, text, make(text)))
    stale = [path for path, text, new in outputs if new != text]
    if args.check:
        for path in stale:
            print(f"{path} is out of date: run python -m tools.doc_tables", file=sys.stderr)
        return 1 if stale else 0
    for path, _, new in outputs:
        if path in stale:
            _write(path, new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
