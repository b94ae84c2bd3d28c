"""The transient onto an orbit (``unirider.control.transient``) and the ride that plays it.

A transient is the orbit's SQP with its ends fixed: from a start, the torques whose replay lands
on the orbit with both feet pushing and the rider seated. At a speed whose orbit steps are the
environment's 10 ms (ω = 2π / (n · 10 ms): 10π with n = 20; 2π / 0.48 with n = 48) the
environment replays it exactly, and the orbit LQR takes over on the orbit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import unirider
from unirider.control import transient
from unirider.evaluation.rollouts import run_episodes

from training.paper import start_state, transient_policy

#: 48 orbit steps of exactly 10 ms per revolution.
OMEGA = 2 * math.pi / 0.48
R_W = unirider.Model().params["r_w"]
QUIET = {
    k: 0.0
    for k in (
        "noise_theta_s",
        "noise_phi",
        "noise_theta_b",
        "noise_theta_w_dot",
        "noise_theta_s_dot",
        "noise_phi_dot",
        "noise_theta_b_dot",
    )
}


def leaned_start(lean: float) -> dict:
    """The orbit start at OMEGA with only the body's angle drawn (±lean)."""
    v = OMEGA * R_W
    return {"start": "orbit", "speed_min": v, "speed_max": v, "time_limit": 2.0, **QUIET, "noise_theta_b": lean}


def test_a_leaned_start_is_planned_onto_the_orbit_and_the_environment_replays_it() -> None:
    config = leaned_start(0.03)
    x0, model = start_state(config, {}, seed=7)
    orbit_start = start_state({**config, "noise_theta_b": 0.0}, {}, seed=7)[0]
    assert abs(x0[3] - orbit_start[3]) > 1e-3  # the start is off the orbit
    tr = transient(OMEGA, x0[:4], x0[4:], 48, model)
    assert tr["reached"] == 1.0 and tr["feasible"], tr
    assert tr["dt_control"] == pytest.approx(0.01, abs=1e-12)
    assert tr["f_saddle"].min() >= 1.0 - 1e-6 and tr["pedal_forces"].min() >= -1e-6
    assert tr["end_miss"] < 1e-6
    np.testing.assert_array_equal(tr["q"][0], x0[:4])
    ep = run_episodes(transient_policy(OMEGA, tr, model), "paper", 1, 7, 0, 1, config, {})[0]
    # The environment's 10 ms steps are the transient's: its states, then the orbit LQR rides on.
    replayed = np.c_[tr["q"], tr["qd"]]
    assert np.abs(ep.states[: len(replayed)] - replayed).max() < 1e-6
    assert ep.truncated and not ep.terminated, ep.termination


def test_the_transient_from_the_orbit_itself_is_the_orbit() -> None:
    config = leaned_start(0.0)
    x0, model = start_state(config, {}, seed=3)
    tr = transient(OMEGA, x0[:4], x0[4:], 48, model)
    orbit = unirider.control.orbit(OMEGA, model)
    assert tr["reached"] == 1.0 and tr["iterations"] == 0
    step = tr["end_step"]
    np.testing.assert_allclose(tr["end"][1:4], orbit["q"][step][1:], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"steps": 0}, "steps"),
        ({"q0": [0.0, math.nan, 0.0, 0.0]}, "q0"),
        ({"q0": [0.0, 0.0, 0.0]}, "q0"),
        ({"omega": True}, "omega"),
        ({"pedal_min": -1.0}, "pedal_min"),
    ],
)
def test_bad_requests_are_value_errors_naming_them(kwargs: dict, word: str) -> None:
    args = {"omega": 10 * math.pi, "q0": [0.0] * 4, "qd0": [10 * math.pi, 0, 0, 0], "steps": 10, **kwargs}
    with pytest.raises((ValueError, TypeError), match=word):
        transient(args.pop("omega"), args.pop("q0"), args.pop("qd0"), args.pop("steps"), **args)


def test_a_transient_policy_refuses_a_batch_and_another_control_step() -> None:
    config = leaned_start(0.0)
    x0, model = start_state(config, {}, seed=3)
    tr = transient(OMEGA, x0[:4], x0[4:], 4, model)
    policy = transient_policy(OMEGA, tr, model)
    with pytest.raises(ValueError, match="one rider"):
        policy.act(np.zeros((2, 20), np.float32))
    with pytest.raises(ValueError, match="10 ms"):
        transient_policy(OMEGA, {**tr, "dt_control": 0.0098}, model)


def test_the_paper_scenario_reports_how_far_its_transient_reached() -> None:
    from training import paper

    planned = paper.planned_transient(None, 0.1, figures=False, steps=2)
    assert 0.0 <= planned["reached"] <= 1.0
    assert planned["tau_t_max"] == paper.TRANSIENT_THIGH_LIMIT and planned["steps"] == 2
    assert ("ride" in planned) == (planned["reached"] == 1.0)
    text = paper.transient_markdown(planned)
    assert f"α = {planned['reached']:.3f}" in text
    assert "transient" not in paper.markdown({"transient": planned})
