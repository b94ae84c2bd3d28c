"""The v1 reward against scripted policies that try to farm it, the versions, and the muscle
actuator. The adversaries play the same 50 test episodes as the README's table
(``python -m tools.adversaries``)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import unirider
from unirider.env import VERSIONS, make_batch, version_config

from tools import adversaries


@pytest.fixture(scope="module")
def v1_duels():
    return adversaries.play(version_config(None), episodes=50)


def test_no_scripted_dither_earns_more_per_step_than_the_plain_lqr(v1_duels) -> None:
    duels, own = v1_duels
    assert own.survival >= 0.85, "the plain trim LQR should ride most test episodes"
    names = [d.name for d in duels]
    assert names == [
        "dither 0.01", "dither 0.02", "dither 0.05", "dither 0.1",
        "square 12.5 Hz", "square 25 Hz", "random-sign", "bang-bang",
    ]  # fmt: skip
    for d in duels:
        # Compared on the episodes both ride to the end: falling earlier is not what loses.
        assert d.both >= 5, f"{d.name}: only {d.both} episodes to compare"
        assert d.per_step_gain < 0.0 and d.gain_ci[1] < 0.0, (
            f"{d.name} earns {d.per_step_gain:+.4f} per step over the LQR (CI {d.gain_ci})"
        )
    # The dithers cross far more often than the LQR, yet are paid at most once per 0.5 s window
    # (a little more per second over the episodes that end inside a window they were paid in).
    dither = duels[0]
    assert dither.crossings_per_s > 5 * own.crossings_per_s
    assert dither.paid_per_s <= 2.05


def test_v0_paid_a_small_dither_more_than_the_lqr() -> None:
    # What v1 fixes: under v0's reward the ±0.01·τmax dither beats the plain LQR per step.
    duels, _ = adversaries.play(version_config(0), episodes=50)
    gains = {d.name: d.per_step_gain for d in duels}
    assert gains["dither 0.01"] > 0.0 and gains["square 25 Hz"] > 0.0, gains


def test_versions_are_registered_and_restore_their_preset() -> None:
    assert unirider.ENV_ID == "unirider/IwaseAstrom-v1"
    v0 = gym.make("unirider/IwaseAstrom-v0").unwrapped.batch.config
    v1 = gym.make("unirider/IwaseAstrom-v1").unwrapped.batch.config
    for name, value in VERSIONS[0].items():
        assert v0[name] == value
    assert (v1["crossing_pay"], v1["w_action_rate_abs"], v1["w_pull"]) == ("window", 3.0, 2.0)
    # A user's config still goes on top of the version's preset, in every form.
    venv = gym.make_vec("unirider/IwaseAstrom-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        config={"w_crossing": 0.5})  # fmt: skip
    assert venv.unwrapped.batch.config["crossing_pay"] == "bucket"
    assert venv.unwrapped.batch.config["w_crossing"] == 0.5
    with pytest.raises(ValueError, match="version"):
        make_batch(1, version=7)


def muscle_batch(n: int = 2, **config) -> unirider._core.Batch:
    return make_batch(n, "ride", seed=3, num_threads=1, config={"actuator": "muscle", **config})


def test_muscles_start_at_rest_under_the_trim_and_join_the_observation() -> None:
    b = muscle_batch()
    names = b.observation_names
    assert b.observation_size == len(names) == 26 and b.obs.shape == (2, 26)
    assert names[20:] == [f"activation_{j}_{s}" for j in ("b", "tL", "tR") for s in ("pos", "neg")]
    b.reset(seed=[5, 6])
    act = b.obs[:, 20:].reshape(2, 3, 2)
    net = act[..., 0] - act[..., 1]
    info = unirider.env.info_arrays(b.info)
    tau_max = np.array([b.params["tau_b_max"], b.params["tau_t_max"], b.params["tau_t_max"]])
    trim = np.stack([info["tau_b"], info["tau_tL"], info["tau_tR"]], axis=1)
    np.testing.assert_allclose(net * tau_max, trim, rtol=1e-5, atol=1e-3)
    assert (act.min(axis=-1) == 0).all(), "at rest one muscle of each pair is off"
    low, high = b.observation_bounds()
    assert (low[20:] == 0).all() and (high[20:] == 1).all()
    # The direct actuator keeps the 20 entries.
    assert make_batch(1).observation_size == 20


def test_a_step_command_reaches_the_body_through_the_activation_lag() -> None:
    b = muscle_batch(1, time_limit=1.0)
    b.reset(seed=1)
    tau0 = unirider.env.info_arrays(b.info)["tau_b"][0]
    step = np.array([[0.2, 0.0, 0.0]])  # +30 N·m on the upper body
    b.step(step)
    tau_b = unirider.env.info_arrays(b.info)["tau_b"][0]
    # After 10 ms the upper body has a fraction of the step: 1 − (15 ms/10 ms)(1 − e^(−10/15)) ≈ 0.28
    # of it on average (from a nonnegative start; some of the start may have to relax at 50 ms).
    frac = (tau_b - tau0) / (0.2 * b.params["tau_b_max"] - tau0)
    assert 0.05 < frac < 0.6, frac
    direct = make_batch(1, "ride", seed=3, num_threads=1, config={"time_limit": 1.0})
    direct.reset(seed=1)
    direct.step(step)
    assert unirider.env.info_arrays(direct.info)["tau_b"][0] == pytest.approx(0.2 * direct.params["tau_b_max"])


def test_muscle_batches_pickle_with_their_activations() -> None:
    b = muscle_batch(3)
    b.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        b.step(rng.uniform(-0.3, 0.3, (3, 3)))
    twin = pickle.loads(pickle.dumps(b))
    np.testing.assert_array_equal(twin.obs, b.obs)
    actions = rng.uniform(-0.3, 0.3, (3, 3))
    b.step(actions)
    twin.step(actions)
    np.testing.assert_array_equal(twin.obs, b.obs)
    np.testing.assert_array_equal(twin.rewards, b.rewards)


@pytest.mark.parametrize(
    ("field", "value"),
    [("muscle_activation_time", 0.0), ("muscle_deactivation_time", float("nan")), ("muscle_activation_time", 100.0),
     ("crossing_window", -1.0), ("w_action_rate_abs", -0.1), ("w_pull", float("inf")), ("actuator", "hydraulic"),
     ("crossing_pay", "always")],
)  # fmt: skip
def test_bad_reward_and_actuator_options_are_refused_by_name(field: str, value) -> None:
    with pytest.raises(ValueError, match=field if field not in ("actuator", "crossing_pay") else value):
        make_batch(1, config={field: value})


def test_a_crossing_window_below_one_control_period_is_refused() -> None:
    """A window shorter than the control period would pay every crossing, as one period does,
    and its index left the counter's range (16 of 452 crossings paid at 1e-20, snapshots
    refused after 300 steps)."""
    from unirider._core import Batch

    for window in (1e-20, 5e-324, 0.0099):
        with pytest.raises(ValueError, match=r"crossing_window = .* must be at least control_period = 0\.01"):
            Batch(1, seed=0, config={"controller": "trim_lqr", "crossing_window": window})


def test_a_crossing_window_of_one_control_period_pays_every_crossing_and_snapshots() -> None:
    from unirider._core import Batch

    b = Batch(4, seed=0, autoreset="disabled", config={"controller": "trim_lqr", "crossing_window": 0.01})
    b.reset(seed=0)
    col = {name: i for i, name in enumerate(b.info_names)}
    crossings = paid = 0
    for _ in range(300):
        b.step(np.zeros((4, 3)))
        crossings += int(b.info[:, col["crossing"]].sum())
        paid += int((b.info[:, col["r_crossing"]] > 0).sum())
    assert crossings > 0 and paid == crossings
    copy = pickle.loads(pickle.dumps(b))
    b.restore(b.snapshot())
    np.testing.assert_array_equal(copy.states(), b.states())
