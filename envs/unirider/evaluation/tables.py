"""The tables of the results: the Markdown comparison table of an evaluation, and CSV text."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from typing import Any

from unirider.evaluation.rollouts import TAU_NAMES


def _num(x: float | None, digits: int) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def interval_text(value: float, ci: Sequence[float] | None, digits: int, scale: float = 1.0, unit: str = "") -> str:
    """``93 % [86, 97]``: a value with its 95 % interval (just the value when it has none)."""
    text = f"{scale * value:.{digits}f}{unit}"
    if ci is None or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in ci):
        return text
    return f"{text} [{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]"


def per_actuator(summary: dict[str, Any], key: str) -> str:
    """``b / tL / tR``: a summary's ``key`` for each of the three actuators."""
    return " / ".join(f"{summary[f'{key}_{n}']:.1f}" for n in TAU_NAMES)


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
        survival = interval_text(s["survival_rate"], s.get("survival_ci95"), 0, 100, " %")
        length = interval_text(s["mean_length_s"], s.get("mean_length_s_ci95"), 2)
        lines.append(
            f"| {name} | {survival} | {length} "
            f"| {s['mean_abs_theta_s']:.3f} / {s['max_abs_theta_s']:.3f} | {s['crossings_per_s']:.2f} "
            f"| {per_actuator(s, 'mean_abs')} | {per_actuator(s, 'peak_abs')} | {per_actuator(s, 'rate_rms')} "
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
