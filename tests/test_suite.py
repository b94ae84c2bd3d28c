"""The suite (``python -m unirider.evaluation suite``) and the track task's metric."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from unirider.evaluation import suite as suite_module
from unirider.evaluation.__main__ import main
from unirider.evaluation.policies import baseline
from unirider.evaluation.suite import SUITE_TASKS, cannot_ride, compact, scores, suite, task_config


def test_the_score_is_zero_at_the_floor_one_at_the_survivable_and_nan_where_they_tie():
    n = 20
    floor, ceiling = np.arange(n) < 10, np.ones(n, bool)
    half = np.arange(n) < 15
    s = scores(
        {"ride": {"lqr": floor, "mpc": ceiling, "x": half}, "balance": {"lqr": ceiling, "mpc": ceiling, "x": half}},
        "lqr",
        {"ride": ceiling, "balance": ceiling},
        resamples=200,
    )
    ride = s["tasks"]["ride"]
    assert ride["lqr"]["score"] == 0.0 and ride["mpc"]["score"] == 1.0 and ride["x"]["score"] == 0.5
    lo, hi = ride["x"]["score_ci95"]
    assert lo < 0.5 < hi
    assert math.isnan(s["tasks"]["balance"]["x"]["score"])
    assert s["iqm"]["x"]["tasks"] == ["ride"] and s["iqm"]["x"]["iqm"] == 0.5


def test_only_episodes_no_reference_rides_lift_a_score_above_one_and_they_are_listed():
    n = 10
    floor = np.arange(n) < 2
    survivable = np.arange(n) < 6
    x = (np.arange(n) < 4) | (np.arange(n) == 9)  # 4 survivable episodes and one beyond the ceiling
    s = scores({"push": {"lqr": floor, "x": x}}, "lqr", {"push": survivable}, resamples=100)["tasks"]["push"]
    assert s["x"]["score"] == pytest.approx((0.5 - 0.2) / (0.6 - 0.2))
    assert s["x"]["beyond"] == 1 and s["x"]["beyond_episodes"] == [9] and s["lqr"]["beyond"] == 0
    y = np.ones(n, bool)
    s = scores({"push": {"lqr": floor, "y": y}}, "lqr", {"push": survivable}, resamples=100)["tasks"]["push"]
    assert s["y"]["score"] > 1 and s["y"]["beyond"] == 4


def test_the_held_out_stream_draws_bodies_and_pushes_from_the_whole_range():
    assert set(SUITE_TASKS) == {"balance", "ride", "push", "track", "cruise"}
    assert "bodies" not in task_config("cruise"), "the range's small riders have no orbits at cruise cadences"
    push = task_config("push")
    assert push["bodies"]["height"] == [1.15, 2.10] and push["bodies"]["mass"] == [20.0, 150.0]
    assert push["push_impulse_max"] == 40.0
    assert "bodies" not in task_config("ride", None)


def test_the_suite_runs_two_policies_on_every_task_and_writes_one_table(tmp_path, capsys):
    out = tmp_path / "suite"
    argv = ["suite", "--policy", "zero", "--policy", "lqr", "--floor", "zero", "--reference", "lqr", "--episodes", "2",
            "--impulses", "0,10", "--default-body", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "suite.json").read_text())
    assert set(result["summary"]) == {"zero", "lqr"} and list(result["summary"]["lqr"]) == list(SUITE_TASKS)
    assert result["scores"]["tasks"]["ride"]["lqr"]["score"] == 1.0
    assert result["ceiling"]["ride"] == {
        "survivable_rate": 1.0, "survivable_ci95": result["ceiling"]["ride"]["survivable_ci95"],
        "references": ["lqr"], "shipped_table": False,
    }  # fmt: skip
    assert (out / "push_curve.png").stat().st_size > 0 and (out / "profiles.png").stat().st_size > 0
    printed = capsys.readouterr().out
    assert "IQM" in printed and "survivable (the score's 1)" in printed and "track (tracked)" in printed
    # The track task's speed changes are measured; the other tasks have none.
    assert result["summary"]["lqr"]["track"]["change_speed_rmse"] > 0
    assert "change_speed_rmse" not in result["summary"]["lqr"]["ride"]
    # rliable's statistics and each policy's wall time.
    profile = result["performance_profile"]
    assert profile["tau"][0] == 0.0 and profile["tau"][-1] == 1.0
    assert profile["policies"]["lqr"]["profile"][0] == 1.0  # every episode is ridden for at least no time
    assert profile["policies"]["lqr"]["profile"][-1] == pytest.approx(
        np.mean(
            [result["summary"]["lqr"][t]["tracking_rate" if t == "track" else "survival_rate"] for t in SUITE_TASKS]
        )
    )
    poi = result["probability_of_improvement"]
    assert poi["lqr"]["zero"]["value"] > 0.5 and poi["lqr"]["zero"]["value"] + poi["zero"]["lqr"]["value"] == 1.0
    assert set(result["optimality_gap"]) == {"zero", "lqr"} and "wall_s" not in result
    assert json.loads((out / "suite_settings.json").read_text())["wall_s"]["lqr"] > 0
    assert "wall time (s)" in printed and "wall time" not in (out / "suite.md").read_text()
    # How each rider pedals (issue 31): a column per measure, "–" where no whole revolution was ridden.
    head = next(line for line in (out / "suite.md").read_text().splitlines() if line.startswith("| policy | task |"))
    assert "| downstroke work (%) | effectiveness (%) |" in head
    assert all(k in result["summary"]["lqr"]["ride"] for k in ("downstroke_work_frac", "force_effectiveness"))
    assert main(["suite", "--policy", "lqr", "--reference", "bogus", "--out", str(tmp_path / "x")]) == 2


def test_a_policy_that_cannot_ride_a_task_scores_nan_there_with_its_reason_and_leaves_the_iqm():
    n = 10
    floor, ceiling, half = np.zeros(n, bool), np.ones(n, bool), np.arange(n) < 5
    survived = {"ride": {"lqr": floor, "mpc": ceiling, "x": half}, "track": {"lqr": floor, "mpc": ceiling}}
    s = scores(
        survived,
        "lqr",
        {"ride": ceiling, "track": ceiling},
        resamples=100,
        unavailable={"track": {"x": "no orbit at 0 rad/s"}},
    )
    assert math.isnan(s["tasks"]["track"]["x"]["score"]) and s["tasks"]["track"]["x"]["n/a"] == "no orbit at 0 rad/s"
    assert s["iqm"]["x"]["tasks"] == ["ride"] and s["iqm"]["x"]["iqm"] == 0.5
    # Without its floor a task has no score for anyone.
    s = scores(
        {"ride": {"mpc": ceiling, "x": half}},
        "lqr",
        {"ride": ceiling},
        resamples=100,
        unavailable={"ride": {"lqr": "why"}},
    )
    assert all(math.isnan(v["score"]) and "n/a" in v for v in s["tasks"]["ride"].values())


def test_the_orbit_lqr_is_n_a_where_it_cannot_ride_and_any_other_error_still_stops_the_suite(monkeypatch):
    # The recovery curve is not under test (the orbit LQR's orbits at ride speeds take ~10 s to solve).
    monkeypatch.setattr(suite_module, "curve", lambda *args: {"points": [], "tolerance": None})
    out = suite(["zero", "lqr", "orbit-lqr"], episodes=1, num_threads=1, floor="zero", references=["lqr"],
                impulses=[0.0], tasks=("balance",), bodies=None, quiet=True)  # fmt: skip
    reason = out["summary"]["orbit-lqr"]["balance"]["n/a"]
    assert "ω = 0.000 rad/s" in reason and "1 to 100 rad/s" in reason
    assert (
        out["scores"]["tasks"]["balance"]["orbit-lqr"]["n/a"] == reason
        and out["scores"]["iqm"]["orbit-lqr"]["tasks"] == []
    )
    assert out["summary"]["lqr"]["balance"]["survival_rate"] == 1.0
    assert "| orbit-lqr | n/a |" in compact(out)
    # A task that does not build at all is an error, not an n/a.
    error = ValueError("something else")
    with pytest.raises(ValueError, match="push_impulse_max"):
        cannot_ride(baseline("orbit-lqr"), "push", 0, {"push_impulse_max": -1.0}, error)
    with pytest.raises(ValueError, match="something else"):
        cannot_ride(baseline("zero"), "balance", 0, {}, error)
    with pytest.raises(ValueError, match="something else"):
        cannot_ride(baseline("lqr"), "balance", 0, {}, error)


def test_a_named_planner_rides_with_its_settings_and_the_one_by_speed_is_the_plain_one_at_rest():
    from unirider.evaluation.agents import load_policy
    from unirider.evaluation.metrics import evaluate_policy
    from unirider.evaluation.policies import ridden_config
    from unirider.evaluation.suite import SUITE_REFERENCES

    assert [load_policy(r).name for r in SUITE_REFERENCES] == list(SUITE_REFERENCES)
    planner = load_policy("mpc_by_speed")
    budget = {"mpc_horizon": 60, "mpc_samples": 128}
    assert (planner.controller, planner.config, planner.spec) == (
        "mpc",
        {"mpc_nominal": "by_speed", **budget},
        "mpc_by_speed",
    )

    # At rest its nominal is the trim LQR: plain mpc's episodes, bit for bit; riding, the orbit LQR's plans.
    def returns(name: str, task: str, config: dict) -> list[float]:
        return evaluate_policy(load_policy(name), task, 2, 0, 1, {"time_limit": 1.0, **config}, None, False)[1].column(
            "return"
        )

    assert returns("mpc_by_speed", "balance", {}) == returns("mpc", "balance", budget)
    one_speed = {"speed_min": 1.0, "speed_max": 1.0}
    assert returns("mpc_by_speed", "ride", one_speed) == returns("mpc_orbit", "ride", {**one_speed, **budget})
    assert returns("mpc_by_speed", "ride", one_speed) != returns("mpc", "ride", {**one_speed, **budget})
    # An evaluation that sets one of its settings otherwise is refused, naming it; so is an unknown name.
    with pytest.raises(ValueError, match="mpc_nominal"):
        ridden_config(planner, {"mpc_nominal": "trim_lqr"})
    with pytest.raises(ValueError, match="mpc_by_speed"):
        load_policy("mpc_bogus")
