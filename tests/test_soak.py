"""Smoke test of the soak script (``tools/soak.py``): every phase runs, the report is sane,
the JSON is written atomically and not overwritten without ``--overwrite``."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def soak(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tools.soak", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_soak_quick(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "soak.json"
    r = soak(
        "--quick", "--steps", "4000", "--sample-every", "1000", "--cycles", "2", "--cache-sets", "2", "--out", str(out)
    )
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(out.read_text())
    assert not report["interrupted"]
    phases = report["phases"]
    assert list(phases) == ["steps", "cycles", "cache"]
    assert phases["steps"]["done"] >= 4000 and phases["steps"]["rate_per_s"] > 0
    assert phases["cycles"]["done"] == 2 and phases["cache"]["done"] == 2
    for name, p in phases.items():
        assert len(p["samples"]) >= 2, name
        if p["rss_start_mb"] is not None:  # Linux
            assert 0 < p["rss_start_mb"] <= p["rss_peak_mb"] and p["rss_end_mb"] <= p["rss_peak_mb"]
    for name in phases:
        assert name in r.stdout  # the table
    assert not list(tmp_path.glob(".*.tmp")), "no temporary file left behind"

    # An existing report is refused (before any work), and replaced with --overwrite.
    before = out.read_text()
    again = soak("--quick", "--phases", "cache", "--cache-sets", "1", "--out", str(out))
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert out.read_text() == before
    again = soak("--quick", "--phases", "cache", "--cache-sets", "1", "--out", str(out), "--overwrite")
    assert again.returncode == 0, again.stdout + again.stderr
    assert list(json.loads(out.read_text())["phases"]) == ["cache"]


def test_soak_rejects_bad_arguments():
    for args in (["--steps", "0"], ["--phases", "bogus"], ["--cycles", "-1"]):
        r = soak("--quick", *args, timeout=60.0)
        assert r.returncode == 2 and "error" in r.stderr, (args, r.stderr)
