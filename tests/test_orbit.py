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


# The perturbation (θs +0.02, θh +0.02, θb −0.03 rad, θ̇w +0.4 rad/s) and draws from the
# ride task's start noise (env/task.rs), uniform in (θs, φ, θb, θ̇w, θ̇s, φ̇, θ̇b). (Of its 22 corners
# tried, one falls at 15 rad/s: all of them at their negative extreme at once.)
def _start(
    ds: float, dphi: float, db: float, dw: float, dsd: float, dpd: float, dbd: float
) -> tuple[list[float], list[float]]:
    return [0.0, ds, ds + dphi, db], [dw, dsd, dsd + dpd, dbd]


NOISE = np.array([0.02, 0.1, 0.05, 0.5, 0.1, 0.2, 0.2])
STARTS = [([0.0, 0.02, 0.02, -0.03], [0.4, 0.0, 0.0, 0.0])] + [
    _start(*draw) for draw in np.random.default_rng(19).uniform(-NOISE, NOISE, size=(4, 7))
]


@pytest.mark.parametrize("omega", [15.0, 18.5])
def test_the_orbit_lqr_rides_ten_seconds_from_perturbed_orbit_starts(model: unirider.Model, omega: float) -> None:
    c = control.OrbitLQR(omega)
    o = c.orbit()
    assert o["feasible"] and c.gains().shape == (o["n"], 3, 8)
    for dq, dqd in STARTS:
        run = model.simulate(
            o["q"][0] + dq, o["qd"][0] + dqd, t_end=10.0, dt=0.002, controller=c, control_period=0.01,
            pedal_mode="project",
        )  # fmt: skip
        assert run["stopped"] is None and run["t"][-1] == pytest.approx(10.0)
        assert run["f_saddle"].min() > 0.0, (omega, dq, dqd)
        assert np.abs(run["cp"]).max() < model.params["saddle_half_length"]
        assert np.abs(run["q"][:, 1]).max() < 0.5 and np.abs(run["q"][:, 3]).max() < 0.8
        assert run["pedal_forces"].min() >= -1e-6
        # It rides at the orbit's speed: about 10 s · ω of wheel angle.
        assert run["q"][-1, 0] - run["q"][0, 0] == pytest.approx(10.0 * omega, abs=1.0)


def test_the_trim_lqr_falls_where_the_orbit_lqr_rides(model: unirider.Model) -> None:
    # The test above would pass for any controller that rides 15 rad/s: the trim LQR does not.
    o = control.orbit(15.0)
    run = model.simulate(o["q"][0], o["qd"][0], t_end=10.0, dt=0.002, controller=control.TrimLQR(15.0),
                         control_period=0.01, pedal_mode="project")  # fmt: skip
    fell = (
        run["stopped"] is not None
        or run["f_saddle"].min() <= 0.0
        or np.abs(run["cp"]).max() > model.params["saddle_half_length"]
        or np.abs(run["q"][:, 1]).max() > 0.5
    )
    assert fell


def test_orbit_lqr_in_the_batch_rides_the_ride_task() -> None:
    from unirider import TERMINATION_NAMES, IwaseAstromEnv

    env = IwaseAstromEnv(task="ride", controller="orbit_lqr", config={"speed_min": 1.0, "speed_max": 1.0})
    assert env.unwrapped.config["controller"] == "orbit_lqr" if hasattr(env.unwrapped, "config") else True
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(1000):
            _, _, terminated, truncated, info = env.step(np.zeros(3))
            assert not terminated, TERMINATION_NAMES[info["termination"]]
        assert abs(info["speed"] - 1.0) < 0.3


def test_orbit_lqr_predicts_on_observations_of_its_own_speed() -> None:
    from unirider import IwaseAstromEnv

    env = IwaseAstromEnv(task="ride", config={"speed_min": 15.0 * 0.225, "speed_max": 15.0 * 0.225})
    obs, _ = env.reset(seed=1)
    c = control.OrbitLQR(15.0)
    action, state = c.predict(obs)
    assert action.shape == (3,) and action.dtype == np.float32 and state is None
    assert np.all(np.abs(action) <= 1.0)
    with pytest.raises(ValueError, match="ω_ref"):
        control.OrbitLQR(18.5).predict(obs)


@pytest.mark.parametrize("omega", [float("nan"), 0.0, 0.5])
def test_orbit_lqr_refuses_speeds_without_an_orbit(omega: float) -> None:
    with pytest.raises(ValueError, match="omega"):
        control.OrbitLQR(omega)


def test_the_frontier_command_sweeps_and_draws(tmp_path, capsys) -> None:
    from training import orbits

    out = tmp_path / "frontier.png"
    assert orbits.main(["--limits", "300", "--start", "30", "--stop", "31", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "highest ω  31.0 rad/s" in printed and "orbit at 10π: yes" in printed
    assert "least tau_t_max with an orbit at 10π: 300.0" in printed
    assert out.stat().st_size > 10_000
    assert orbits.main(["--limits", "300", "--out", str(out)]) == 2, "an existing figure is kept"


def test_the_least_limit_bisection_keeps_its_bracket(capsys) -> None:
    from training import orbits

    # One step from [200, 250]: 225 N·m has an orbit at 10π (209.375 does, 206.25 does not).
    assert orbits.least_limit(200.0, 250.0, steps=1) == (200.0, 225.0)
    assert orbits.main(["--least", "250", "300"]) == 2, "an orbit at both ends is no bracket"
    assert "need no orbit at 10π with 250.0" in capsys.readouterr().out


NO_NOISE = {
    f"noise_{k}": 0.0 for k in ("theta_s", "phi", "theta_b", "theta_w_dot", "theta_s_dot", "phi_dot", "theta_b_dot")
}


def test_cruise_starts_on_the_orbit_of_its_speed_and_rewards_its_posture() -> None:
    from unirider import IwaseAstromEnv

    assert "cruise" in unirider.TASKS
    env = IwaseAstromEnv(task="cruise", controller="orbit_lqr", config=NO_NOISE)
    r_w = unirider.Model().params["r_w"]
    speeds = set()
    for seed in range(12):
        env.reset(seed=seed)
        _, _, terminated, _, info = env.step(np.zeros(3))
        assert not terminated
        speeds.add(round(info["omega_ref"] * r_w, 9))
        # On the orbit the upright term is whole: θs*, θb* are the orbit's.
        assert info["r_upright"] == pytest.approx(1.0, abs=1e-6)
    assert speeds <= {2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0} and len(speeds) >= 4
    # Measured from the trim instead, the term would be below 0.999 at every step of the
    # 3 m/s orbit (0.17–0.99, the trim's θs and θb differ from the orbit's by up to 0.1 rad).
    o = control.orbit(3.0 / r_w)
    for q in o["q"][:-1]:
        trim = control.trim(3.0 / r_w, q[0])["q"]
        assert math.exp(-0.5 * (((q[1] - trim[1]) / 0.05) ** 2 + ((q[3] - trim[3]) / 0.1) ** 2)) < 0.999


def test_cruise_is_ridden_by_the_orbit_lqr_and_not_by_the_trim_lqr() -> None:
    from unirider import IwaseAstromVectorEnv

    for controller, rides in [("orbit_lqr", True), ("trim_lqr", False)]:
        env = IwaseAstromVectorEnv(8, task="cruise", controller=controller)
        env.reset(seed=3)
        ended = np.zeros(8, bool)
        for _ in range(300):
            _, _, terminated, _, _ = env.step(np.zeros((8, 3), np.float32))
            ended |= terminated
        assert ended.any() != rides, (controller, ended)
        assert ended.all() != rides, (controller, ended)


def test_the_planner_plans_around_the_orbit_lqr() -> None:
    model = unirider.Model()
    o = control.orbit(15.0)
    q0, qd0 = o["q"][0] + [0, 0.02, 0.02, -0.03], o["qd"][0] + [0.4, 0, 0, 0]
    planner = control.MPC(15.0, horizon=10, samples=4, nominal="orbit_lqr")
    planner.reset(q0)
    run = model.simulate(q0, qd0, t_end=1.0, dt=0.002, controller=planner, control_period=0.01, pedal_mode="project")
    assert run["stopped"] is None and run["f_saddle"].min() > 0 and np.abs(run["cp"]).max() < 0.12
    # Around the trim LQR the same start falls (the test above: the trim LQR does not ride 15 rad/s).
    planner = control.MPC(15.0, horizon=10, samples=4)
    planner.reset(q0)
    run = model.simulate(q0, qd0, t_end=1.0, dt=0.002, controller=planner, control_period=0.01, pedal_mode="project")
    assert run["stopped"] is not None or run["f_saddle"].min() <= 0 or np.abs(run["cp"]).max() > 0.12
    with pytest.raises(ValueError, match="mpc_nominal.*orbit_lqr"):
        control.MPC(15.0, nominal="orbit")


def test_the_by_speed_planner_is_the_trim_lqrs_at_rest_and_the_orbit_lqrs_where_it_rides() -> None:
    from unirider import IwaseAstromEnv

    def ride(task: str, nominal: str, speeds: dict[str, float]) -> np.ndarray:
        config = {"mpc_nominal": nominal, "mpc_horizon": 10, "mpc_samples": 4, **speeds}
        env = IwaseAstromEnv(task=task, controller="mpc", config=config)
        obs = [env.reset(seed=5)[0]]
        for _ in range(40):
            obs.append(env.step(np.zeros(3, np.float32))[0])
        return np.array(obs)

    rest, moving = {"speed_min": 0.0, "speed_max": 0.0}, {"speed_min": 1.0, "speed_max": 1.0}
    assert np.array_equal(ride("ride", "by_speed", rest), ride("ride", "trim_lqr", rest))
    assert np.array_equal(ride("ride", "by_speed", moving), ride("ride", "orbit_lqr", moving))
    assert not np.array_equal(ride("ride", "trim_lqr", moving), ride("ride", "orbit_lqr", moving))
    # `track` reaches 0 m/s, where there is no orbit: the orbit LQR's planner is refused there,
    # the one by speed is not.
    grid = {"speed_min": 0.0, "speed_max": 1.0, "speed_step": 1.0}
    with pytest.raises(ValueError, match="orbits are solved for wheel speeds 1 to 100"):
        IwaseAstromEnv(task="track", controller="mpc", config={"mpc_nominal": "orbit_lqr", **grid})
    IwaseAstromEnv(task="track", controller="mpc", config={"mpc_nominal": "by_speed", **grid}).reset(seed=0)


def test_cruise_without_an_orbit_at_a_speed_is_refused_naming_it() -> None:
    from unirider import IwaseAstromEnv

    with pytest.raises(ValueError, match=r"no feasible orbit at ω = 22.222 rad/s \(ground speed 5.000 m/s\)"):
        IwaseAstromEnv(task="cruise", params={"tau_t_max": 60.0}, config={"speed_min": 5.0, "speed_max": 5.0})


def test_the_paper_task_rides_its_noisy_orbit_starts_only_with_the_firmer_orbit_lqr() -> None:
    # Issue 31: at 10π with 250 N·m thighs the orbit LQR's default firmness lifts off from the
    # paper task's noisy orbit starts within seconds; the task's own (orbit_torque_scale 4) rides.
    from unirider import IwaseAstromVectorEnv

    n, steps = 12, 1000
    survived = {}
    for scale in (1.0, None):  # None: the task's preset
        config = {"start": "orbit"} if scale is None else {"start": "orbit", "orbit_torque_scale": scale}
        env = IwaseAstromVectorEnv(n, task="paper", controller="orbit_lqr", params={"tau_t_max": 250.0}, config=config)
        assert env.batch.config["orbit_torque_scale"] == (scale or 4.0)
        env.reset(seed=2**63)
        ended = np.zeros(n, bool)
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(np.zeros((n, 3), np.float32))
            ended |= terminated & ~ended
        survived[scale] = int((~ended).sum())
    assert survived[None] >= n - 2 and survived[1.0] <= 2, survived


@pytest.mark.parametrize("scale", [0.0, -1.0, 1000.0, float("nan")])
def test_a_bad_orbit_torque_scale_is_refused_naming_it(scale: float) -> None:
    with pytest.raises(ValueError, match="orbit_torque_scale"):
        unirider._core.Batch(1, task="paper", config={"orbit_torque_scale": scale})
