"""Writing results: the Markdown comparison table, CSV and strict JSON text, and files and
folders written atomically (a reader never sees half a file, nor half a run folder)."""

from __future__ import annotations

import contextlib
import csv
import importlib
import io
import json
import math
import os
import platform
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from unirider.evaluation.rollouts import TAU_NAMES


def safe_name(name: str) -> str:
    """A policy name as part of a file name (``episodes_<name>.csv``)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _num(x: float | None, digits: int) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def interval_text(value: float, ci: Sequence[float] | None, digits: int, scale: float = 1.0, unit: str = "") -> str:
    """``93 % [86, 97]``: a value with its 95 % interval (just the value when it has none)."""
    text = f"{scale * value:.{digits}f}{unit}"
    if ci is None or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in ci):
        return text
    return f"{text} [{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]"


def markdown_table(summary: dict[str, dict[str, Any]]) -> str:
    """The comparison table (one row per policy), survival and mean length with their 95 %
    intervals (Wilson; bootstrap over episodes)."""
    head = (
        "| policy | survival [95 % CI] | mean length (s) [95 % CI] | mean / max abs θs (rad) | MBP/CP crossings per s "
        "| mean abs τ b / tL / tR (N·m) | peak abs τ b / tL / tR (N·m) | torque step RMS b / tL / tR (N·m) "
        "| pedal violations | speed RMSE (m/s) | work (J/m) |"
    )
    sep = "|" + "---|" * (head.count("|") - 1)
    lines = [head, sep]
    for name, s in summary.items():
        tri = lambda key: " / ".join(f"{s[f'{key}_{n}']:.1f}" for n in TAU_NAMES)  # noqa: E731
        survival = interval_text(s["survival_rate"], s.get("survival_ci95"), 0, 100, " %")
        length = interval_text(s["mean_length_s"], s.get("mean_length_s_ci95"), 2)
        lines.append(
            f"| {name} | {survival} | {length} "
            f"| {s['mean_abs_theta_s']:.3f} / {s['max_abs_theta_s']:.3f} | {s['crossings_per_s']:.2f} "
            f"| {tri('mean_abs')} | {tri('peak_abs')} | {tri('rate_rms')} "
            f"| {s['pedal_violations']} | {s['speed_rmse']:.3f} | {_num(s['work_per_m'], 1)} |"
        )
    return "\n".join(lines)


def csv_text(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as CSV text, one column per key of the first row."""
    f = io.StringIO(newline="")
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    return f.getvalue()


def jsonable(x: Any) -> Any:
    """NaN/inf → None, numpy scalars → Python, recursively (strict JSON)."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_text(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and ``os.replace`` (never half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def json_text(obj: Any) -> str:
    """Strict, indented JSON (NaN → null) with a final newline."""
    return json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"


def write_json(path: Path, obj: Any) -> None:
    write_text(path, json_text(obj))


def staging_folder(out: Path) -> Path:
    """A new empty folder beside ``out`` (same file system, so it can be renamed onto it)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=out.parent, prefix=f"{out.name}.tmp-"))


def check_run_out(out: Path, overwrite: bool) -> None:
    """Refuses an existing non-empty run folder ``out`` unless ``overwrite`` (``FileExistsError``)."""
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out} exists and is not a folder: choose another --out")
    if not overwrite and out.is_dir() and any(out.iterdir()):
        raise FileExistsError(
            f"--out {out} exists and is not empty (an earlier run?): pass --overwrite to replace it "
            "once the new run completes, or choose another --out"
        )


def replace_folder(new: Path, out: Path) -> None:
    """Puts the folder ``new`` at ``out``; an existing ``out`` is removed only once ``new`` is
    there (and put back if the move fails)."""
    if not out.exists():
        os.replace(new, out)
        return
    aside = Path(tempfile.mkdtemp(dir=out.parent, prefix=f"{out.name}.old-"))
    try:
        os.replace(out, aside / out.name)
        try:
            os.replace(new, out)
        except BaseException:
            os.replace(aside / out.name, out)
            raise
    except BaseException:
        with contextlib.suppress(OSError):
            aside.rmdir()  # only if empty: never the earlier run
        raise
    shutil.rmtree(aside, ignore_errors=True)


def versions(framework: str) -> dict[str, str]:
    """The versions a training run records: unirider, its RL ``framework`` (a module name, e.g.
    ``"stable_baselines3"`` or ``"ray"``), gymnasium, torch, numpy, Python and the machine."""
    import gymnasium
    import torch

    import unirider

    return {
        "unirider": unirider.__version__,
        framework: importlib.import_module(framework).__version__,
        "gymnasium": gymnasium.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
