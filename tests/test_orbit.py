"""Periodic orbits (spec §8.3) and the orbit LQR that rides them."""

from __future__ import annotations

import math

import numpy as np
import pytest

import unirider
from unirider import control


@pytest.fixture(scope="module")
def model() -> unirider.Model:
    return unirider.Model()


@pytest.mark.parametrize("omega", [15.0, 25.0])
def test_orbits_at_human_cadences_re_simulate_step_by_step(model: unirider.Model, omega: float) -> None:
    o = control.orbit(omega)
    assert o["feasible"], o["max_defect"]
    n, substeps, dt = o["n"], o["substeps"], o["dt_control"]
    assert o["period"] == pytest.approx(2 * math.pi / omega, rel=1e-15)
    assert dt == pytest.approx(o["period"] / n, rel=1e-15)
    assert n % 2 == 0 and abs(dt - 0.01) < 0.001
    q, qd, tau = o["q"], o["qd"], o["tau"]
    assert q.shape == (n + 1, 4) and qd.shape == (n + 1, 4) and tau.shape == (n, 3)
    np.testing.assert_allclose(q[-1], q[0] + [2 * math.pi, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(qd[-1], qd[0], atol=1e-12)
    assert o["pedal_forces"].shape == (n * substeps, 2)
    assert o["f_saddle"].shape == o["cp"].shape == (n * substeps,)
    limits = model.params["tau_b_max"], model.params["tau_t_max"], model.params["tau_t_max"]
    assert np.all(np.abs(tau) <= np.array(limits) + 1e-9)
    worst = 0.0
    for k in range(n):
        run = model.simulate(q[k], qd[k], tau=tau[k], t_end=dt, dt=dt / substeps)
        assert run["stopped"] is None
        worst = max(worst, np.abs(run["q"][-1] - q[k + 1]).max(), np.abs(run["qd"][-1] - qd[k + 1]).max())
        # Every physics sub-step: both feet push, the rider sits near the saddle's centre.
        rows = slice(k * substeps, (k + 1) * substeps)
        np.testing.assert_allclose(run["pedal_forces"][:-1], o["pedal_forces"][rows], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(run["f_saddle"][:-1], o["f_saddle"][rows], rtol=1e-9, atol=1e-9)
        assert run["pedal_forces"].min() >= 5.0 - 1e-6
        assert run["f_saddle"].min() >= 150.0 - 1e-6
        assert np.abs(run["cp"]).max() <= 0.05 + 1e-9
    assert worst < 1e-9 and o["max_defect"] < 1e-9, worst


def test_the_orbit_at_15_rad_s_uses_small_torques() -> None:
    # The probe: RMS 4 / 19 / 19 N·m, peaks about 40 N·m (with other margins).
    tau = control.orbit(15.0)["tau"]
    assert np.abs(tau).max() < 60.0
    rms = np.sqrt((tau**2).mean(axis=0))
    assert rms[1] == pytest.approx(rms[2], rel=1e-9), "the legs' halves are mirror images"
    assert 10.0 < rms[1] < 30.0, rms


@pytest.mark.parametrize(
    ("options", "word"),
    [
        ({"cp_max": 0.2}, "cp_max"),
        ({"n": 7}, "n = 7"),
        ({"saddle_min": 0.0}, "saddle_min"),
        ({"pedal_min": float("nan")}, "pedal_min"),
        ({"substeps": 0}, "substeps"),
        ({"reach_max": 1.0}, "reach_max"),
    ],
)
def test_bad_options_are_value_errors_naming_them(options: dict[str, float], word: str) -> None:
    with pytest.raises(ValueError, match=word):
        control.orbit(15.0, **options)


@pytest.mark.parametrize("omega", [float("nan"), 0.0, -3.0, 1e3])
def test_bad_speeds_are_value_errors(omega: float) -> None:
    with pytest.raises(ValueError, match="omega"):
        control.orbit(omega)


def test_unknown_options_are_type_errors() -> None:
    with pytest.raises(TypeError):
        control.orbit(15.0, margin=3.0)
