"""The push task from Python and the recovery curve (``python -m unirider.evaluation push-curve``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from unirider.env import make_batch
from unirider.evaluation.__main__ import main
from unirider.evaluation.policies import baseline
from unirider.evaluation.push_curve import curve, tolerance


def test_the_push_task_reports_its_push_in_the_info_and_refuses_bad_fields():
    b = make_batch(1, "push", seed=3, autoreset="disabled", controller="trim_lqr",
                   config={"push_interval": 0, "push_start": 0.2, "push_impulse_min": 5, "push_impulse_max": 5,
                           "push_direction": "forward"})  # fmt: skip
    b.reset(seed=3)
    col = list(b.info_names).index("push_force")
    forces = []
    for _ in range(40):
        b.step(np.zeros((1, 3)))
        forces.append(float(np.asarray(b.info)[0, col]))
    assert forces[20:30] == [50.0] * 10 and not any(forces[:20]) and not any(forces[30:])
    with pytest.raises(ValueError, match="push_duration = 0.015 s must be a whole multiple"):
        make_batch(1, "push", config={"push_duration": 0.015})
    with pytest.raises(ValueError, match="push_impulse_max = -1"):
        make_batch(1, "push", config={"push_impulse_max": -1})


def test_the_tolerance_is_the_last_impulse_of_the_unbroken_run_above_the_threshold():
    assert tolerance([0, 5, 10, 15], [1.0, 0.95, 0.85, 0.95]) == 5
    assert tolerance([10, 0, 5], [0.2, 0.9, 0.9]) == 5
    assert tolerance([0, 5], [0.8, 1.0]) is None
    assert tolerance([0, 5], [math.nan, math.nan]) is None


def test_a_harder_push_is_recovered_less_and_the_curve_stops_once_nothing_survives():
    lqr = curve(baseline("lqr"), 4, impulses=[30.0, 5.0])
    rates = [p["rate"] for p in lqr["points"]]
    assert [p["impulse"] for p in lqr["points"]] == [0.0, 5.0, 30.0]
    assert rates[0] >= rates[2] and rates[2] == 0.0
    zero = curve(baseline("zero"), 2, impulses=[5.0])
    assert zero["tolerance"] is None and [p["run"] for p in zero["points"]] == [True, False]


def test_push_curve_writes_its_files_together(tmp_path, capsys):
    out = tmp_path / "curve"
    assert (
        main(
            [
                "push-curve",
                "--policy",
                "lqr",
                "--policy",
                "zero",
                "--episodes",
                "2",
                "--impulses",
                "0,20",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == [
        "push_curve.json",
        "push_curve.md",
        "push_curve.png",
        "push_curve_settings.json",
    ]
    result = json.loads((out / "push_curve.json").read_text())
    assert set(result) == {"lqr", "zero"} and "push tolerance" in capsys.readouterr().out
    assert (
        main(["push-curve", "--policy", "lqr", "--episodes", "1", "--out", str(out)]) == 2
    )  # an earlier curve is kept


@pytest.mark.parametrize("task", ["push", "track"])
def test_a_pickled_batch_resumes_its_pushes_and_speed_changes_bit_for_bit(task):
    import pickle

    b = make_batch(2, task, seed=1, controller="trim_lqr", config={"speed_change_interval": 0.5, "push_start": 0.3})
    b.reset(seed=4)
    for _ in range(60):
        b.step(np.zeros((2, 3)))
    copy = pickle.loads(pickle.dumps(b))
    for _ in range(150):
        b.step(np.zeros((2, 3)))
        copy.step(np.zeros((2, 3)))
        assert np.array_equal(np.asarray(b.obs), np.asarray(copy.obs)) and np.array_equal(
            np.asarray(b.info), np.asarray(copy.info), equal_nan=True
        )
