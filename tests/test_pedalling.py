"""The pedalling measures (``unirider.evaluation.pedalling``): a hand computation on one
revolution, the revolutions they count, and the crank torques they read from the core."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from unirider import _core
from unirider.evaluation.pedalling import COLUMNS, pedalling, whole_revolutions

QUARTER = math.pi / 2


def one_revolution(sign: float = 1.0) -> np.ndarray:
    return sign * QUARTER * np.arange(5.0)


def test_one_revolution_by_hand():
    # The left foot holds 2 N·m on its crank all the way round: each quarter turn is π/2 · 2 = π J
    # of positive work, the first two quarters (left pedal from top to bottom) in its downstroke.
    # The right foot does nothing. Total forces 40 N (left) and 10 N (right), crank 0.1 m:
    # effectiveness = 4π / (0.1 · (40 + 10) · 2π) = 0.4.
    torque = np.column_stack([np.full(5, 2.0), np.zeros(5)])
    total = np.column_stack([np.full(5, 40.0), np.full(5, 10.0)])
    m = pedalling(one_revolution(), torque, total, r_p=0.1)
    assert m == pytest.approx(
        {"pedal_revolutions": 1.0, "crank_work_J": 4 * math.pi, "downstroke_work_frac": 0.5, "force_effectiveness": 0.4}
    )


def test_the_downstroke_is_where_the_pedal_goes_down():
    # The right foot pushes only while its pedal (half a turn behind) descends: the last two
    # quarters. Row values are trapezoid-averaged per step: 0, 0, 1, 2 N·m over the four steps.
    torque = np.column_stack([np.zeros(5), [0.0, 0.0, 0.0, 2.0, 2.0]])
    total = np.column_stack([np.full(5, 30.0), np.full(5, 30.0)])
    m = pedalling(one_revolution(), torque, total, r_p=0.1)
    assert m["downstroke_work_frac"] == 1.0
    assert m["crank_work_J"] == pytest.approx(QUARTER * 3)
    # A foot braking in its upstroke (negative work) is no positive work anywhere.
    braking = torque.copy()
    braking[:, 0] = [-1.0, -1.0, -1.0, -1.0, -1.0]
    b = pedalling(one_revolution(), braking, total, r_p=0.1)
    assert b["downstroke_work_frac"] == 1.0
    assert b["crank_work_J"] == pytest.approx(QUARTER * 3 - 2 * math.pi)


def test_riding_backwards_mirrors_riding_forwards():
    torque = np.column_stack([np.full(5, 2.0), np.zeros(5)])
    total = np.column_stack([np.full(5, 40.0), np.full(5, 10.0)])
    forward = pedalling(one_revolution(), torque, total, r_p=0.1)
    backward = pedalling(one_revolution(-1.0), -torque, total, r_p=0.1)
    assert backward == pytest.approx(forward)


def test_only_whole_revolutions_count():
    theta = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 6.5, 7.0])
    assert whole_revolutions(theta) == (1, 8)  # 6.5 ≥ 2π: rows 0..7
    assert whole_revolutions(theta[:7]) == (0, 0)
    # Rocking back and forth turns no revolution, however far the crank travels.
    rocking = 2.0 * np.sin(np.linspace(0, 20, 200))
    m = pedalling(rocking, np.ones((200, 2)), np.ones((200, 2)), r_p=0.1)
    assert m["pedal_revolutions"] == 0.0
    assert all(math.isnan(m[k]) for k in COLUMNS[1:])


def test_a_still_posture_puts_no_net_torque_on_the_cranks():
    # At a standstill trim nothing accelerates, so the ground pushes nowhere and the wheel's
    # moment balance leaves the two feet's crank torques equal and opposite; and the total
    # pedal force is at least its part along the shank.
    names = [f["name"] for f in _core.INFO_FIELDS]
    still = {
        f"noise_{k}": 0.0 for k in ("theta_s", "phi", "theta_b", "theta_w_dot", "theta_s_dot", "phi_dot", "theta_b_dot")
    }
    batch = _core.Batch(6, task="balance", seed=1, config={**still, "controller": "trim_lqr"})
    batch.reset(seed=3)
    info = batch.info
    left, right = info[:, names.index("crank_torque_L")], info[:, names.index("crank_torque_R")]
    assert np.abs(left).min() > 0.1  # a real torque on each crank
    np.testing.assert_allclose(left + right, 0.0, atol=1e-2)
    for side in "LR":
        assert (
            info[:, names.index(f"pedal_total_{side}")] >= np.abs(info[:, names.index(f"pedal_force_{side}")]) - 1e-9
        ).all()


def test_the_study_writes_each_speed_and_refuses_to_overwrite(tmp_path, capsys):
    from training import pedalling as study

    out = tmp_path / "pedalling"
    args = ["--out", str(out), "--policy", "orbit_lqr", "--episodes", "1", "--time-limit", "1.0"]
    assert study.main(args) == 0
    results = json.loads((out / "pedalling.json").read_text())
    assert len(results) == len(study.CRUISE_SPEEDS) + 1
    for omega, by_policy in results.items():
        r = by_policy["orbit_lqr"]
        assert (out / f"crank_torque_{float(omega):.1f}.png").stat().st_size > 0
        # From its own orbit the orbit LQR pedals a second at every speed: whole revolutions.
        assert r["pedalled"] == 1 and 0 < r["downstroke_work_frac"] <= 1, omega
        assert len(r["torque_profile"]) == 360 // study.BIN_DEG
        assert all(math.isfinite(v) for v in r["torque_profile"])
    table = (out / "pedalling.md").read_text()
    assert "| 31.4 | orbit_lqr |" in table and "Kautz" in table
    before = (out / "pedalling.json").read_bytes()
    assert study.main(args) == 2
    assert "overwrite" in capsys.readouterr().err
    assert (out / "pedalling.json").read_bytes() == before


@pytest.mark.parametrize("bad", [["--episodes", "0"], ["--time-limit", "0"], ["--time-limit", "nan"]])
def test_the_study_refuses_bad_numbers(tmp_path, bad):
    from training import pedalling as study

    with pytest.raises(SystemExit) as e:
        study.main(["--out", str(tmp_path / "p"), *bad])
    assert e.value.code == 2 and not (tmp_path / "p").exists()
