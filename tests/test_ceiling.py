"""The suite's ceiling (``unirider.evaluation.ceiling``), track's criterion of following the
reference (``metrics.tracking_lost``) and the aggregate statistics (``unirider.evaluation.aggregate``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from unirider.evaluation import aggregate, ceiling
from unirider.evaluation.__main__ import main
from unirider.evaluation.metrics import TRACK_SETTLE, TRACK_TOLERANCE, TRACK_WINDOW, reference_changes, tracking_lost

DT = 0.01


# --- the shipped table ------------------------------------------------------------------------------


def test_the_shipped_table_is_that_of_todays_test_episodes():
    """Fails when the suite's test episodes (starts, bodies, pushes, speed changes) or the
    dynamics change without the table being recomputed (``unirider-evaluate ceiling``)."""
    table = ceiling.shipped()
    assert table is not None, f"no ceiling table at {ceiling.SHIPPED}"
    assert list(table["tasks"]) == list(ceiling.SUITE_TASKS)
    for task, entry in table["tasks"].items():
        config = ceiling.task_config(task)
        assert entry["config"] == json.loads(json.dumps(config)), f"{task}: the held-out configuration changed"
        assert ceiling.fingerprint(task, table["seed"], config) == entry["fingerprint"], (
            f"{task}: the test episodes changed; recompute the table: python -m unirider.evaluation ceiling "
            f"--episodes {table['episodes']} --out DIR, and copy DIR/ceiling.json to {ceiling.SHIPPED}"
        )
        union = np.zeros(table["episodes"], bool)
        for ref, ridden in entry["ridden_by"].items():
            assert ref in ceiling.REFERENCES
            if not ridden.startswith("n/a"):
                assert len(ridden) == table["episodes"]
                union |= ceiling.from_bits(ridden)
        assert ceiling.bits(union) == entry["survivable"]


def test_the_command_recomputes_the_first_episodes_and_matches_the_table(capsys):
    argv = ["ceiling", "--check", "--episodes", "2", "--task", "balance", "--task", "ride", "--reference", "lqr",
            "--reference", "split-lqr", "--no-progress"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    assert "matches the shipped table" in capsys.readouterr().out


def test_a_table_that_disagrees_is_found_out():
    table = ceiling.shipped()
    ride = json.loads(json.dumps(table["tasks"]["ride"]))
    ride["ridden_by"] = {ref: r if r.startswith("n/a") else r[:2] for ref, r in ride["ridden_by"].items()}
    got = {"seed": table["seed"], "episodes": 2, "tasks": {"ride": ride}}
    assert ceiling.differences(got, table) == []
    assert "holds" in ceiling.differences({**got, "episodes": table["episodes"] + 1}, table)[0]
    lqr = got["tasks"]["ride"]["ridden_by"]["trim_lqr"]
    got["tasks"]["ride"]["ridden_by"]["trim_lqr"] = ("0" if lqr[0] == "1" else "1") + lqr[1:2]
    got["tasks"]["ride"]["fingerprint"] = "0" * 32
    found = ceiling.differences(got, table)
    assert len(found) == 2 and "test episodes changed" in found[0] and "trim_lqr rides" in found[1]


def test_the_shipped_table_counts_only_for_its_own_episodes():
    table = ceiling.shipped()
    config = ceiling.task_config("push")
    n = table["episodes"]
    got = ceiling.shipped_survivable("push", table["seed"], n + 5, config)
    assert got is not None and len(got) == n + 5 and not got[n:].any()
    assert ceiling.bits(got[:n]) == table["tasks"]["push"]["survivable"]
    assert ceiling.shipped_survivable("push", table["seed"] + 1, n, config) is None  # another stream
    assert ceiling.shipped_survivable("push", table["seed"], n, ceiling.task_config("push", None)) is None


def test_the_clairvoyant_planner_is_a_reference_the_command_rides(tmp_path, monkeypatch, capsys):
    """``--reference mpc_clairvoyant`` rides its episodes with the planner told the episode's
    future (``mpc_clairvoyant``); a smaller budget than the shipped one, for time."""
    name, settings = ceiling.REFERENCES["mpc_clairvoyant"]
    assert name == "mpc" and settings["mpc_clairvoyant"] is True
    monkeypatch.setitem(
        ceiling.REFERENCES, "mpc_clairvoyant", (name, {**settings, "mpc_horizon": 20, "mpc_samples": 8})
    )
    out = tmp_path / "ceiling"
    argv = ["ceiling", "--task", "push", "--reference", "mpc_clairvoyant", "--episodes", "1", "--default-body",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    table = json.loads((out / "ceiling.json").read_text())
    assert table["references"] == ["mpc_clairvoyant"]
    ridden = table["tasks"]["push"]["ridden_by"]["mpc_clairvoyant"]
    assert len(ridden) == 1 and ridden in "01", ridden


# --- track's criterion -------------------------------------------------------------------------------


def test_a_rider_on_the_reference_tracks_and_one_at_its_own_speed_does_not():
    n = 1001
    omega = np.full(n, 2.0)
    omega[400:] = 4.0  # a step at 4 s
    on = np.zeros(n)
    on[400 : 400 + round(1.5 / DT)] = -0.8  # catches up within the settling time
    assert tracking_lost(on, omega, DT) is None
    stays = on.copy()
    stays[400:] = -0.6  # rides on at the old speed
    lost = tracking_lost(stays, omega, DT)
    assert lost == pytest.approx(4.0 + TRACK_SETTLE + TRACK_WINDOW - DT)  # the first window checked ends there
    # Before the first change too: from the settling time after the reset.
    drift = np.where(np.arange(n) > 300, 0.5, 0.0)
    # The 0.5-s average passes 0.3 m/s once 31 of its 50 rows are past row 300.
    assert tracking_lost(drift, np.full(n, 2.0), DT) == pytest.approx(3.31)
    # The tolerance holds the averaged error: a ripple larger than it, averaging to 0, tracks.
    ripple = 2 * TRACK_TOLERANCE * np.sin(2 * np.pi * np.arange(n) * DT / TRACK_WINDOW)
    assert tracking_lost(ripple, np.full(n, 2.0), DT) is None


def test_a_ramps_grid_moves_are_one_change():
    omega = np.full(1000, 1.0)
    for k, step in enumerate(range(200, 300, 20)):
        omega[step:] = 1.0 + 0.1 * (k + 1)
    omega[700:] = 0.5
    assert reference_changes(omega, DT) == [(200, 280), (700, 700)]


# --- the aggregate statistics ------------------------------------------------------------------------


def test_the_probability_of_improvement_is_rlibales_and_the_profile_ends_at_the_success_rate():
    metrics = aggregate.require_rliable()
    rng = np.random.default_rng(1)
    a = np.minimum(rng.random((40, 3)) * 1.4, 1.0)
    b = np.minimum(rng.random((40, 3)) * 1.2, 1.0)
    ours = np.mean([aggregate.probability_of_improvement(a[:, t], b[:, t]) for t in range(3)])
    assert ours == pytest.approx(metrics.probability_of_improvement(a, b))
    scores = {"a": {f"t{t}": a[:, t] for t in range(3)}, "b": {f"t{t}": b[:, t] for t in range(3)}}
    stats = aggregate.statistics(scores, reps=200)
    assert stats == aggregate.statistics(scores, reps=200), "deterministic"
    pa = stats["probability_of_improvement"]["a"]["b"]
    assert pa["value"] == pytest.approx(ours) and pa["ci95"][0] <= ours <= pa["ci95"][1]
    assert stats["probability_of_improvement"]["b"]["a"]["value"] == pytest.approx(1 - ours)
    profile = stats["performance_profile"]["policies"]["a"]["profile"]
    assert profile[0] == 1.0 and profile[-1] == pytest.approx((a >= 1.0).mean())
    assert np.all(np.diff(profile) <= 0)
    gap = stats["optimality_gap"]["a"]
    assert gap["value"] == pytest.approx(metrics.aggregate_optimality_gap(a))
    assert gap["ci95"][0] <= gap["value"] <= gap["ci95"][1]
    # A policy without a task: its own tasks only, and pairs over the tasks both ride.
    del scores["b"]["t2"]
    stats = aggregate.statistics(scores, reps=50)
    assert stats["optimality_gap"]["b"]["tasks"] == ["t0", "t1"]
    assert stats["probability_of_improvement"]["a"]["b"]["tasks"] == ["t0", "t1"]


def test_without_rliable_the_suite_says_what_to_install(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "rliable", None)
    with pytest.raises(ImportError, match=r"unirider\[stats\]"):
        aggregate.require_rliable()
