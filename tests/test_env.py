"""The single-rider Gymnasium environment: API conformance, errors, pedal rules, rendering."""

import pickle
import warnings

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import unirider
from gymnasium.utils.env_checker import check_env
from unirider import ENV_ID, INFO_NAMES, TERMINATION_NAMES, IwaseAstromEnv


@pytest.mark.parametrize("task", unirider.TASKS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_without_warnings(task, render_mode):
    env = gym.make(ENV_ID, task=task, render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_registration_and_spaces():
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, IwaseAstromEnv)
    assert env.unwrapped.task == "ride"
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    assert env.observation_space.shape == (20,)
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    assert env.metadata["render_fps"] == 100


def test_info_has_every_quantity_and_reward_is_the_sum_of_its_terms():
    env = IwaseAstromEnv(task="balance")
    _, info = env.reset(seed=0)
    assert set(INFO_NAMES) <= set(info)
    _, reward, _, _, info = env.step(np.array([0.01, 0.02, 0.02]))
    terms = [info[k] for k in INFO_NAMES if k.startswith("r_")]
    assert reward == pytest.approx(sum(terms))
    assert info["f_saddle"] > 300.0
    assert isinstance(info["crossing"], bool) and isinstance(info["termination"], int)


def test_seeded_resets_are_deterministic():
    env = IwaseAstromEnv()
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=42)
        trace = [obs]
        for k in range(20):
            trace.append(env.step(np.full(3, 0.01 * k))[0])
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(env.reset(seed=43)[0], runs[0][0])


@pytest.mark.parametrize(
    "action, message",
    [
        (np.array([0.0, np.nan, 0.0]), "finite"),
        (np.array([np.inf, 0.0, 0.0]), "finite"),
        (np.zeros(2), "shape"),
        (np.zeros((1, 3)), "shape"),
        ("push", "numbers"),
    ],
)
def test_bad_actions_raise_before_stepping(action, message):
    env = IwaseAstromEnv()
    env.reset(seed=1)
    before = env.batch.states().copy()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.batch.states(), before)


def test_out_of_box_actions_are_clipped_and_counted():
    env = IwaseAstromEnv()
    env.reset(seed=2)
    *_, info = env.step(np.array([0.0, 0.0, 0.0]))
    assert not info["action_clipped"]
    obs, *_, info = env.step(np.array([3.0, 0.0, -2.0]))
    assert info["action_clipped"]
    np.testing.assert_array_equal(obs[17:20], [1.0, 0.0, -1.0])


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match="unknown task"):
        IwaseAstromEnv(task="juggle")
    with pytest.raises(ValueError, match="w_efort"):
        IwaseAstromEnv(config={"w_efort": 1.0})
    with pytest.raises(ValueError, match="whole multiple"):
        IwaseAstromEnv(physics_dt=0.003)
    with pytest.raises(ValueError, match="glue"):
        IwaseAstromEnv(pedal_mode="glue")
    with pytest.raises(ValueError, match="designed for control_period"):
        IwaseAstromEnv(controller="trim_lqr", control_period=0.02)
    with pytest.raises(ValueError, match="render_mode"):
        IwaseAstromEnv(render_mode="ascii")
    env = IwaseAstromEnv()
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 1.0})


def pull_with_both_legs(pedal_mode):
    """One step with both thighs pulling back hard (the feet would have to pull the pedals)."""
    env = IwaseAstromEnv(task="balance", pedal_mode=pedal_mode)
    env.reset(seed=3)
    return env.step(np.array([0.0, -0.6, -0.6]))[4]


def test_pedal_modes():
    free = pull_with_both_legs("free")
    assert not free["action_altered"]
    assert free["pedal_violation"] > 0.0 and free["violation_steps"] > 0
    clip = pull_with_both_legs("clip")
    assert clip["action_altered"] and clip["tau_tL"] == 0.0 and clip["tau_tR"] == 0.0
    project = pull_with_both_legs("project")
    assert project["action_altered"]
    # Near the trim a torque that keeps both feet pushing exists: the projection finds it.
    assert project["pedal_violation"] == 0.0 and project["violation_steps"] == 0
    assert min(project["pedal_force_L"], project["pedal_force_R"]) > -1e-6


def test_pedal_mode_is_an_environment_option_not_a_parameter():
    env = IwaseAstromEnv(task="balance", pedal_mode="clip")
    assert env.batch.config["pedal_mode"] == "clip" and "pedal_mode" not in env.batch.params
    same = IwaseAstromEnv(task="balance", config={"pedal_mode": "clip"})
    assert same.batch.config == env.batch.config
    for a in (env, same):
        a.reset(seed=3)
    np.testing.assert_array_equal(env.step(np.array([0.0, -0.6, -0.6]))[0], same.step(np.array([0.0, -0.6, -0.6]))[0])
    with pytest.raises(ValueError, match=r"pedal_mode is not a model parameter.*config=\{\"pedal_mode\""):
        IwaseAstromEnv(params={"pedal_mode": "clip"})


def test_in_batch_controller_rides_with_zero_residual():
    env = IwaseAstromEnv(task="ride", controller="trim_lqr", config={"speed_min": 1.0, "speed_max": 1.0})
    env.reset(seed=4)
    for _ in range(150):
        _, _, terminated, truncated, info = env.step(np.zeros(3))
        assert not terminated, TERMINATION_NAMES[info["termination"]]
    assert abs(info["speed"] - 1.0) < 0.3


def test_zero_torque_rider_falls_with_a_reason_and_finite_observations():
    env = IwaseAstromEnv(task="balance")
    env.reset(seed=5)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(np.zeros(3))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert obs in env.observation_space
        if terminated:
            break
    assert terminated and TERMINATION_NAMES[info["termination"]] != "none"


def test_truncation_at_the_time_limit():
    env = IwaseAstromEnv(controller="trim_lqr", time_limit=0.05, config={"speed_min": 1.0, "speed_max": 1.0})
    env.reset(seed=6)
    done = [env.step(np.zeros(3))[2:4] for _ in range(5)]
    assert done[-1] == (False, True) and all(d == (False, False) for d in done[:-1])


def test_render_rgb_array_frame():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=7)
    env.step(np.zeros(3))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # something is drawn
    env.close()


def test_render_human_without_display_is_harmless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = IwaseAstromEnv(render_mode="human")
    env.reset(seed=8)
    env.step(np.zeros(3))
    assert env.render() is None
    env.close()


@pytest.mark.parametrize("dumps, loads", [(pickle.dumps, pickle.loads), (cloudpickle.dumps, cloudpickle.loads)])
def test_pickled_env_continues_identically(dumps, loads):
    env = IwaseAstromEnv(render_mode="rgb_array")
    env.reset(seed=9)
    for _ in range(5):
        env.step(np.full(3, 0.02))
    env.render()
    copy = loads(dumps(env))
    for k in range(10):
        a = np.array([0.01 * k, 0.02, -0.01])
        np.testing.assert_array_equal(env.step(a)[0], copy.step(a)[0])
    # Later resets draw from the same streams too.
    np.testing.assert_array_equal(env.reset()[0], copy.reset()[0])


def test_sb3_attribute_is_lazy():
    assert unirider.sb3.make_vec_env is not None


def test_in_batch_split_lqr_falls_quickly_as_the_spec_reports():
    env = IwaseAstromEnv(task="ride", controller="split_lqr")
    env.reset(seed=10)
    for step in range(100):  # noqa: B007 (read after the loop: the step it fell at)
        *_, terminated, _, info = env.step(np.zeros(3))
        if terminated:
            break
    assert terminated and step < 50, "spec §8.1: the paper's split LQR falls within ~0.07 s"
