"""The Python API of the physics core: values, shapes, and every error path."""

import math
import pickle

import numpy as np
import pytest
import unirider

REST = ([math.pi / 2, -0.05, -0.05, 0.0], [0.0] * 4, [0.0] * 3)
MOVING = ([0.7, -0.05, -0.04, 0.02], [4.0, 0.1, -0.2, 0.3], [3.0, 10.0, 2.0])


@pytest.fixture(scope="module")
def model():
    return unirider.Model()


def test_defaults_and_overrides():
    params = unirider.Model().params
    # pedal_mode is the environment's (Batch(...).config), no model parameter.
    assert params["m_b"] == 32.16 and "pedal_mode" not in params
    assert unirider._core.Batch(1, seed=0).config["pedal_mode"] == "project"
    assert len(params) == 32
    m = unirider.Model({"m_b": 25.0, "mbp_force": "paper"})
    assert m.params["m_b"] == 25.0 and m.params["mbp_force"] == "paper"
    assert m.params["m_h"] == params["m_h"]


@pytest.mark.parametrize("suffix", ["toml", "json"])
def test_from_file(tmp_path, suffix):
    path = tmp_path / f"rider.{suffix}"
    path.write_text('m_b = 25.0\nmbp_force = "paper"\n' if suffix == "toml" else '{"m_b": 25.0, "mbp_force": "paper"}')
    m = unirider.Model.from_file(str(path))
    assert m.params["m_b"] == 25.0 and m.params["mbp_force"] == "paper"
    moved = tmp_path / f"moved.{suffix}"
    moved.write_text('pedal_mode = "clip"\n' if suffix == "toml" else '{"pedal_mode": "clip"}')
    with pytest.raises(ValueError, match="pedal_mode is not a model parameter.*config"):
        unirider.Model.from_file(str(moved))


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"m_q": 1.0}, "m_q"),
        ({"m_b": -1.0}, "m_b"),
        ({"J_t": 0.0}, "J_t"),
        ({"l_t": float("nan")}, "l_t"),
        ({"R": 0.1}, "r_h"),
        ({"l_s": 0.9}, "cannot reach"),
        ({"mbp_force": "glue"}, "glue"),
        ({"pedal_mode": "glue"}, r"pedal_mode is not a model parameter.*config=\{\"pedal_mode\""),
        ({"pedal_mode": "clip"}, r"pedal_mode is not a model parameter.*Model.simulate"),
        ({"m_b": "heavy"}, "m_b"),
    ],
)
def test_invalid_parameters_raise_value_error(overrides, message):
    with pytest.raises(ValueError, match=message):
        unirider.Model(overrides)


def test_unreadable_file(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        unirider.Model.from_file(str(tmp_path / "missing.toml"))
    bad = tmp_path / "rider.yaml"
    bad.write_text("m_b: 3")
    with pytest.raises(ValueError, match="file type"):
        unirider.Model.from_file(str(bad))


def test_rest_quantities(model):
    qdd = model.accelerations(*REST)
    assert qdd.shape == (4,) and qdd.dtype == np.float64
    s = model.saddle(*REST)
    assert set(s) == {"cp", "tau_s", "f_paper", "f_saddle", "f_saddle_t", "mbp", "mbp_w", "mbp_h", "mbp_b", "mbp_q"}
    # The paper's F is the hip's own load, the saddle carries most of the rider (spec §5).
    assert s["f_paper"] == pytest.approx(8.52 * 9.81, rel=0.01)
    assert 480 < s["f_saddle"] < 520
    assert s["mbp"] == pytest.approx(s["cp"] + s["mbp_w"] + s["mbp_h"] + s["mbp_b"] + s["mbp_q"])
    p = model.pedal_forces(*REST)
    assert p.shape == (2,) and (p > 0).all()


def test_pedal_affine_predicts_pedal_forces(model):
    q, qd, tau = MOVING
    p0, g = model.pedal_affine(q, qd)
    assert p0.shape == (2,) and g.shape == (2, 3)
    np.testing.assert_allclose(p0 + g @ np.array(tau), model.pedal_forces(q, qd, tau), rtol=1e-9)


def test_accepts_lists_tuples_and_arrays_of_any_float_dtype(model):
    q, qd, tau = MOVING
    a = model.accelerations(q, qd, tau)
    b = model.accelerations(tuple(q), np.array(qd, dtype=np.float32).astype(np.float64), np.array(tau))
    np.testing.assert_allclose(a, b)
    np.testing.assert_allclose(model.accelerations(np.array(q, dtype=np.float32), qd, tau), a, rtol=1e-5)


def test_energy_is_conserved_by_passive_simulation():
    m = unirider.Model({"C_ws": 0.0})
    q0, qd0 = [0.3, -0.05, -0.05, 0.0], [2.0, 0.3, -0.2, 0.1]
    run = m.simulate(q0, qd0, tau=[0.0, 0.0, 0.0], t_end=0.4, dt=0.001)
    assert run["stopped"] is None
    energies = [sum(m.energy(q, qd)) for q, qd in zip(run["q"], run["qd"], strict=True)]
    assert max(energies) - min(energies) < 1e-6


def test_simulate_shapes_and_per_step_torques(model):
    q, qd, _ = MOVING
    n = 50
    run = model.simulate(q, qd, tau=np.zeros((n, 3)), t_end=0.05, dt=0.001)
    assert run["t"].shape == (n + 1,) and run["q"].shape == (n + 1, 4) and run["tau"].shape == (n + 1, 3)
    assert run["pedal_forces"].shape == (n + 1, 2) and run["f_saddle"].shape == (n + 1,)
    np.testing.assert_allclose(run["q"][0], q)
    with pytest.raises(ValueError, match="rows"):
        model.simulate(q, qd, tau=np.zeros((n + 1, 3)), t_end=0.05, dt=0.001)


def test_simulation_stops_where_the_legs_cannot_reach():
    # Released from rest the rider falls: the run ends early and says why, without NaN.
    run = unirider.Model().simulate([0.3, -0.05, -0.05, 0.0], [2.0, 0, 0, 0], t_end=3.0, dt=0.001)
    assert run["stopped"] is not None and "cannot reach" in run["stopped"]
    assert np.isfinite(run["q"]).all() and run["t"][-1] < 3.0


def test_positions(model):
    pos = model.positions(MOVING[0])
    names = {
        "wheel",
        "saddle",
        "hip",
        "hip_joint",
        "body",
        "knee_L",
        "knee_R",
        "pedal_L",
        "pedal_R",
        "thigh_L",
        "thigh_R",
        "shank_L",
        "shank_R",
    }
    assert names <= set(pos)
    assert all(v.shape == (2,) for v in pos.values())
    knee_to_joint = np.linalg.norm(pos["hip_joint"] - pos["knee_L"])
    assert knee_to_joint == pytest.approx(model.params["l_t"])


@pytest.mark.parametrize(
    "args, message",
    [
        (([0, 0, 0], [0] * 4, [0] * 3), r"q must have shape \(4,\)"),
        (([0] * 4, [[0] * 4], [0] * 3), r"qd must have shape \(4,\)"),
        (([0] * 4, [0] * 4, [0, 0, float("nan")]), "tau must be finite"),
        (([float("inf"), 0, 0, 0], [0] * 4, [0] * 3), "q must be finite"),
        (([0] * 4, [0] * 4, "abc"), "tau must be an array"),
        (([0.45 + math.pi, 0.0, 2.5, 0.0], [0] * 4, [0] * 3), "leg L cannot reach"),
    ],
)
def test_bad_input_raises_value_error(model, args, message):
    with pytest.raises(ValueError, match=message):
        model.accelerations(*args)
    with pytest.raises(ValueError, match=message):
        model.saddle(*args)


def test_simulate_rejects_bad_arguments(model):
    q, qd, _ = MOVING
    with pytest.raises(ValueError, match="dt"):
        model.simulate(q, qd, t_end=0.1, dt=0.0)
    with pytest.raises(ValueError, match="t_end"):
        model.simulate(q, qd, t_end=float("nan"), dt=0.001)
    with pytest.raises(ValueError, match="shape"):
        model.simulate(q, qd, tau=np.zeros((3, 2)), t_end=0.003, dt=0.001)
    with pytest.raises(ValueError, match='unknown pedal_mode "glue"'):
        model.simulate(q, qd, t_end=0.003, dt=0.001, pedal_mode="glue")


@pytest.mark.parametrize("mode", ["project", "clip", "free"])
def test_simulate_applies_the_environments_pedal_rule(mode):
    """simulate(pedal_mode=m) at dt = physics_dt is the environment's step under pedal_mode=m,
    bit for bit: the same rule at every integration step."""
    batch = unirider._core.Batch(1, "balance", seed=3, config={"pedal_mode": mode})
    batch.reset(seed=3)
    start = batch.states()[0].copy()
    action = np.array([0.1, -0.6, -0.6])  # both thighs pull: the feet would have to pull
    batch.step(action[None, :])
    run = unirider.Model().simulate(start[:4], start[4:], tau=action * 150.0, t_end=0.01, dt=0.002, pedal_mode=mode)
    assert run["stopped"] is None and len(run["t"]) == 6
    np.testing.assert_array_equal(np.concatenate([run["q"][-1], run["qd"][-1]]), batch.states()[0])
    given = unirider.Model().simulate(start[:4], start[4:], tau=action * 150.0, t_end=0.01, dt=0.002)
    np.testing.assert_array_equal(given["tau"], np.tile(action * 150.0, (6, 1)))
    if mode == "clip":
        assert (run["tau"][:, 1:] == 0.0).all() and (run["tau"][:, 0] == 15.0).all()
    if mode == "project":
        assert run["pedal_forces"].min() > -1e-6 and given["pedal_forces"].min() < 0.0


def test_model_pickles():
    m = unirider.Model({"m_b": 25.0})
    assert pickle.loads(pickle.dumps(m)).params == m.params
