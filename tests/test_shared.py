"""The pieces shared by the three forms of the environment and by the training scripts."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from unirider import ENV_ID, IwaseAstromEnv
from unirider.env import EnvOptions, make_batch


def test_env_options_make_the_batch_make_batch_makes():
    options = EnvOptions(
        task="balance", pedal_mode="clip", controller="trim_lqr", time_limit=0.5, config={"w_speed": 0.3}
    )
    a = options.make_batch(3, seed=5, num_threads=1, autoreset="disabled")
    b = make_batch(
        3,
        "balance",
        seed=5,
        num_threads=1,
        autoreset="disabled",
        pedal_mode="clip",
        controller="trim_lqr",
        time_limit=0.5,
        config={"w_speed": 0.3},
    )
    assert a.config == b.config and a.model.params == b.model.params
    assert a.config["controller"] == "trim_lqr" and a.config["time_limit"] == 0.5 and a.max_steps == 50
    a.reset()
    b.reset()
    np.testing.assert_array_equal(a.obs, b.obs)


def rendered(form):
    """(environment, frame(env) → rider 0's frame, step(env, actions) → observations) of one form, reset."""
    if form == "Env":
        env = IwaseAstromEnv(render_mode="rgb_array")
        env.reset(seed=1)
        return env, lambda e: e.render(), lambda e, a: e.step(a[0])[0]
    if form == "VectorEnv":
        env = gym.make_vec(
            ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array", num_threads=1
        )
        env.reset(seed=1)
        return env, lambda e: e.render()[0], lambda e, a: e.step(a)[0]
    from unirider.sb3 import make_vec_env

    venv = make_vec_env(2, seed=1, num_threads=1, render_mode="rgb_array")
    venv.reset()
    return venv, lambda e: e.get_images()[0], lambda e, a: e.step(a)[0]


@pytest.mark.parametrize("form", ["Env", "VectorEnv", "SB3 VecEnv"])
def test_every_form_pickles_after_rendering_and_renders_again(form):
    if form == "SB3 VecEnv":
        pytest.importorskip("stable_baselines3")
    env, frame, step = rendered(form)
    first = frame(env)
    copy = pickle.loads(pickle.dumps(env))
    inner = copy if form == "SB3 VecEnv" else copy.unwrapped
    assert inner._frames._renderer is None  # the renderer (and any window) stays behind
    assert frame(copy).shape == first.shape
    a = np.full((2, 3), 0.02, np.float32)
    np.testing.assert_array_equal(step(env, a), step(copy, a))
    np.testing.assert_array_equal(frame(copy), frame(env))
    env.close()
    copy.close()


def test_run_episodes_counts_the_batch_max_steps_on_the_progress_bar():
    from unirider.evaluation.policies import baseline
    from unirider.evaluation.rollouts import run_episodes

    class Bar:
        total, n = None, 0

        def reset(self, total=None):
            self.total, self.n = total, 0

        def update(self, n=1):
            self.n += n

    bar = Bar()
    episodes = run_episodes(baseline("split-lqr"), episodes=2, num_threads=1, config={"time_limit": 0.37}, progress=bar)
    assert bar.total == bar.n == 37  # ceil(0.37 / 0.01), whether or not the riders last that long
    assert all(ep.steps <= 37 for ep in episodes)


def test_scale_actions_clips_then_scales():
    from unirider.env import scale_actions

    np.testing.assert_array_equal(scale_actions(np.array([[-3.0, 0.5, 2.0]]), 0.1), np.array([[-0.1, 0.05, 0.1]]))
