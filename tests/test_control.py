"""The baseline controllers (spec §8) from Python: trims, the two LQRs, their policies."""

import math

import numpy as np
import pytest
import unirider
from unirider import control

TAU_MAX = np.array([150.0, 150.0, 150.0])


@pytest.fixture(scope="module")
def model():
    return unirider.Model()


@pytest.fixture(scope="module")
def trim_lqr_4():
    return control.TrimLQR(4.0)


def test_trim_fields_and_a_trim_really_is_one(model):
    t = control.trim(4.0, 1.0)
    assert set(t) >= {"q", "qd", "tau", "qdd", "pedal_forces", "f_saddle", "exact"}
    assert t["q"].shape == (4,) and t["qd"].shape == (4,) and t["tau"].shape == (3,)
    assert t["qdd"].shape == (4,) and t["pedal_forces"].shape == (2,)
    assert t["exact"] is True
    # Independently of the solver: the model's q̈ at the trim's state and torques.
    qdd = model.accelerations(t["q"], t["qd"], t["tau"])
    assert np.abs(qdd).max() < 1e-9
    assert -0.06 < t["q"][1] < -0.04 and t["q"][2] == t["q"][1] and t["q"][3] == 0.0
    assert np.abs(t["tau"]).max() <= 13.0 and 470.0 < t["f_saddle"] < 515.0
    assert (t["pedal_forces"] >= 20.0 - 1e-6).all()
    np.testing.assert_allclose(model.pedal_forces(t["q"], t["qd"], t["tau"]), t["pedal_forces"], atol=1e-9)


def test_trim_table_marks_the_dead_windows(model):
    table = control.trim_table(4.0, n=72)
    assert len(table) == 72
    angles = np.array([t["theta_w"] for t in table])
    np.testing.assert_allclose(angles, 2 * np.pi * np.arange(72) / 72)
    exact = np.array([t["exact"] for t in table])
    assert 0 < (~exact).sum() < 20
    assert all(0.05 < a % np.pi < 0.7 for a in angles[~exact])
    for t in table:
        qdd = model.accelerations(t["q"], t["qd"], t["tau"])
        assert np.abs(qdd[1:]).max() < 1e-9  # saddle, hip and body always held
        if t["exact"]:
            assert abs(qdd[0]) < 1e-9
    # The same table for a model passed explicitly.
    assert control.trim_table(4.0, 72, model)[5]["q"][1] == table[5]["q"][1]


def test_trim_lqr_rides_10_s_at_4_rad_s_with_the_feet_pushing(model, trim_lqr_4):
    t = control.trim(4.0, 0.0)
    q0 = t["q"] + [0.0, 0.02, 0.02, 0.0]
    r = model.simulate(q0, t["qd"], t_end=10.0, dt=0.001, controller=trim_lqr_4, control_period=0.01)
    assert r["stopped"] is None
    assert r["t"][-1] == pytest.approx(10.0)
    assert (r["pedal_forces"] >= 0.0).all(), r["pedal_forces"].min()
    assert (r["f_saddle"] > 0.0).all()
    assert np.abs(r["cp"]).max() < 0.01 and np.abs(r["q"][:, 1]).max() < 0.1
    # Still rolling at the reference speed.
    assert abs(r["q"][-1, 0] - q0[0] - 40.0) < 1.0


def test_split_lqr_falls_within_a_fraction_of_a_second(model):
    for omega in (10 * math.pi, 4.0):
        r = model.simulate(np.zeros(4), [omega, 0, 0, 0], t_end=1.0, controller=control.SplitLQR(omega))
        off = np.flatnonzero(np.abs(r["cp"]) > 0.12)
        fell = r["t"][off[0]] if off.size else r["t"][-1]
        assert r["stopped"] is not None or off.size
        assert fell < 0.2
        # The leg rule: thigh torques never pull and only one leg pushes at a time.
        assert (r["tau"][:, 1:] >= 0).all() and (r["tau"][:, 1] * r["tau"][:, 2] == 0).all()


def test_act_reset_and_gains(model, trim_lqr_4):
    c = control.TrimLQR(4.0, model)
    t = control.trim(4.0, 0.7)
    c.reset(t["q"])
    assert c.theta_w0 == t["q"][0]
    tau = c.act(t["q"], t["qd"], 0.0)
    assert tau.shape == (3,) and tau.dtype == np.float64
    k = c.gains()
    assert k.shape == (72, 3, 8) and np.isfinite(k).all()
    assert c.angles().shape == (72,)
    step = c.step(t["q"], t["qd"], 0.0)
    assert step["feasible"] and np.allclose(step["tau"], tau)
    g = control.SplitLQR(4.0).gains()
    assert g["k_ws"].shape == (4,) and g["k_b"].shape == (2,)
    assert g["k_ws"][1] < 0  # a forward lean asks for a forward wheel torque


def observation(q, qd, omega_ref, wheel_error):
    """An observation in the environment's layout (rust/unirider/src/observation.rs)."""
    o = np.zeros(20, dtype=np.float32)
    o[0:2] = math.sin(q[0]), math.cos(q[0])
    o[2:5] = q[1], q[2] - q[1], q[3]
    o[5:9] = qd[0], qd[1], qd[2] - qd[1], qd[3]
    o[9:12] = omega_ref, qd[0] - omega_ref, wheel_error
    return o


@pytest.mark.parametrize("make", [control.TrimLQR, control.SplitLQR])
def test_predict_on_observations_matches_act(make):
    c = make(4.0)
    t = control.trim(4.0, 1.2)
    q = t["q"] + [0.0, 0.01, -0.02, 0.03]
    qd = t["qd"] + [0.3, 0.05, 0.0, -0.1]
    c.reset(q - [0.05, 0, 0, 0])  # wheel-angle error 0.05 at t = 0
    tau = c.act(q, qd, 0.0)
    obs = observation(q, qd, 4.0, 0.05)
    actions, state = c.predict(obs)
    assert state is None and actions.shape == (3,) and actions.dtype == np.float32
    np.testing.assert_allclose(actions * TAU_MAX, np.clip(tau, -TAU_MAX, TAU_MAX), atol=0.05)
    batch = np.stack([obs, observation(q, qd, 2.0, 0.0), obs])
    policy = control.TrimLQRPolicy() if make is control.TrimLQR else control.SplitLQRPolicy()
    a2, _ = policy.predict(batch, None, None, deterministic=True)
    assert a2.shape == (3, 3) and a2.dtype == np.float32 and (np.abs(a2) <= 1).all()
    np.testing.assert_array_equal(a2[0], actions)
    np.testing.assert_array_equal(a2[2], actions)


@pytest.mark.parametrize("make", [control.TrimLQR, control.SplitLQR])
def test_a_controllers_predict_is_itself_at_its_own_speed(make):
    omega = 10 * math.pi  # not a float32: the observation holds float32(omega)
    c = make(omega)
    t = control.trim(omega, 0.8)
    q = t["q"] + [0.0, 0.01, -0.02, 0.03]
    qd = t["qd"] + [0.3, 0.05, 0.0, -0.1]
    obs = np.stack([observation(q, qd, omega, 0.05), observation(q, qd, omega, -0.05)])
    actions, _ = c.predict(obs)
    assert actions.shape == (2, 3) and (np.abs(actions) <= 1).all()
    # The same rows at another reference speed are not this controller's to act on.
    other = np.stack([obs[0], observation(q, qd, 4.0, 0.05)])
    with pytest.raises(ValueError, match=r"row 1 has ω_ref = 4 rad/s"):
        c.predict(other)
    # The policy follows each row's own reference instead.
    policy = control.TrimLQRPolicy() if make is control.TrimLQR else control.SplitLQRPolicy()
    a, _ = policy.predict(other)
    assert a.shape == (2, 3)


def test_the_controller_names_are_exported_once():
    assert unirider._core.CONTROLLERS == control.CONTROLLERS
    assert control.CONTROLLERS[:4] == ("trim_lqr", "split_lqr", "mpc", "orbit_lqr")  # a new one comes after
    obs = observation([0.3, -0.05, -0.05, 0.0], [0.0] * 4, 0.0, 0.0)
    for name in control.CONTROLLERS:
        if name == "orbit_lqr":
            # At standstill there is no revolution to ride (tests/test_orbit.py rides it).
            with pytest.raises(ValueError, match="omega = 0 rad/s"):
                unirider._core.baseline_actions(name, obs)
            with pytest.raises(ValueError, match="omega = 0 rad/s"):
                unirider._core.Batch(1, "balance", seed=0, config={"controller": name})
            continue
        if name == "muscle_lqr":
            # It commands muscles: observations and environments without them are refused
            # (tests/test_muscle_lqr.py rides it with them).
            with pytest.raises(ValueError, match='actuator = "muscle"'):
                unirider._core.baseline_actions(name, obs)
            with pytest.raises(ValueError, match='actuator = "muscle"'):
                unirider._core.Batch(1, "balance", seed=0, config={"controller": name})
            continue
        if name == "mpc":
            # The planner keeps a plan between steps: no policy of single observations.
            with pytest.raises(ValueError, match="no policy of single observations"):
                unirider._core.baseline_actions(name, obs)
        else:
            assert unirider._core.baseline_actions(name, obs).shape == (3,)
        assert unirider._core.Batch(1, "balance", seed=0, config={"controller": name}).config["controller"] == name
    for none in (None, "none"):
        assert unirider._core.Batch(1, "balance", seed=0, config={"controller": none}).config["controller"] is None
    assert unirider._core.Batch(1, "balance", seed=0).config["controller"] is None
    with pytest.raises(ValueError, match='unknown baseline controller "none"'):
        unirider._core.baseline_actions("none", obs)


def test_linear_algebra_pieces():
    t = control.trim(2.0, 0.9)
    a, b = control.linearize(t["q"], t["qd"], t["tau"])
    assert a.shape == (8, 8) and b.shape == (8, 3)
    m = unirider.Model()
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        fd = (m.accelerations(t["q"] + dq, t["qd"], t["tau"]) - m.accelerations(t["q"] - dq, t["qd"], t["tau"])) / (
            2 * h
        )
        np.testing.assert_allclose(a[4:, j], fd, rtol=1e-5, atol=1e-5)
    ad, bd = control.zoh(a, b, 0.01)
    assert ad.shape == (8, 8) and bd.shape == (8, 3)
    x, k = control.dare([[-0.9, -0.3], [0.7, 0.1]], [[1.0], [1.0]], [[1.0, 0.0], [0.0, 3.0]], [[0.1]])
    np.testing.assert_allclose(x, [[4.7687, 0.9438], [0.9438, 3.2369]], atol=1e-4)
    x, k = control.care([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    np.testing.assert_allclose(k, [[1.0, math.sqrt(3.0)]], atol=1e-10)


def test_bad_input_is_a_value_error(model):
    with pytest.raises(ValueError, match="omega"):
        control.TrimLQR(float("nan"))
    with pytest.raises(ValueError, match="omega"):
        control.SplitLQR(float("inf"))
    with pytest.raises(ValueError, match="omega"):
        control.trim(float("nan"), 0.0)
    with pytest.raises(ValueError, match="n must be"):
        control.trim_table(4.0, n=2)
    c = control.TrimLQR(4.0)
    with pytest.raises(ValueError, match=r"q must have shape \(4,\)"):
        c.act([0.0, 0.0, 0.0], [0.0] * 4, 0.0)
    with pytest.raises(ValueError, match="finite"):
        c.act([0.0, float("nan"), 0.0, 0.0], [0.0] * 4, 0.0)
    with pytest.raises(ValueError, match="obs must have shape"):
        c.predict(np.zeros((2, 19), dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        c.predict(np.full(20, np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="not a unirider controller"):
        model.simulate(np.zeros(4), np.zeros(4), controller=object())
    with pytest.raises(ValueError, match="unknown baseline"):
        unirider._core.baseline_actions("pid", np.zeros(20))
    with pytest.raises(ValueError):
        control.dare([[1.0, 2.0]], [[1.0]], [[1.0]], [[1.0]])
