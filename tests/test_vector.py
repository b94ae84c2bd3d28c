"""The native Gymnasium VectorEnv and the Rust batch under it."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import NormalizeObservation, NormalizeReward, RecordEpisodeStatistics
from unirider import ENV_ID, INFO_NAMES, IwaseAstromVectorEnv
from unirider._core import Batch


def make(num_envs=4, **kwargs):
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def actions(num_envs, step, first=0):
    i = np.arange(first, first + num_envs)[:, None]
    k = np.arange(3)[None, :]
    return 0.05 * np.sin(0.37 * step + 1.3 * i + 2.1 * k)


def test_make_vec_gives_the_native_vector_env():
    env = make(3, num_threads=2, task="balance")
    assert isinstance(env.unwrapped, IwaseAstromVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.num_envs == 3 and env.unwrapped.num_threads == 2
    assert env.observation_space.shape == (3, 20) and env.action_space.shape == (3, 3)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, 20) and obs.dtype == np.float32
    assert set(info) == set(INFO_NAMES)
    obs, reward, terminated, truncated, info = env.step(actions(3, 0))
    assert reward.shape == terminated.shape == truncated.shape == (3,)
    assert all(v.shape == (3,) for v in info.values())
    assert info["crossing"].dtype == np.bool_


def trace(env, steps, first=0):
    obs, _ = env.reset(seed=11)
    out = [obs]
    for s in range(steps):
        out.append(env.step(actions(env.num_envs, s, first))[0])
    return np.array(out)


def test_bit_identical_for_threads_and_num_envs():
    one = trace(make(4, num_threads=1), 80)
    two = trace(make(4, num_threads=2), 80)
    np.testing.assert_array_equal(one, two)
    # Rider i depends on (seed, i) only: the first 3 of 4 riders match a batch of 3.
    three = trace(make(3, num_threads=2), 80)
    np.testing.assert_array_equal(one[:, :3], three)


def test_bit_identical_for_batch_splits():
    whole = Batch(4, "ride", seed=5, num_threads=2)
    parts = [Batch(2, "ride", seed=5, first_rider=f, num_threads=1) for f in (0, 2)]
    for b in [whole, *parts]:
        b.reset()
    for s in range(60):
        whole.step(actions(4, s))
        for p, f in zip(parts, (0, 2), strict=True):
            p.step(actions(2, s, f))
        np.testing.assert_array_equal(whole.obs, np.concatenate([p.obs for p in parts]))
        np.testing.assert_array_equal(whole.info, np.concatenate([p.info for p in parts]))


def test_next_step_autoreset():
    env = make(4, task="balance", num_threads=2)  # without torque the riders fall within ~1 s
    env.reset(seed=3)
    zero = np.zeros((4, 3))
    for _ in range(400):
        _, _, terminated, truncated, _ = env.step(zero)
        done = terminated | truncated
        if done.any():
            break
    assert done.any()
    obs, reward, terminated, truncated, info = env.step(np.ones((4, 3)))  # ignored for the done riders
    assert np.all(reward[done] == 0.0)
    assert not terminated[done].any() and not truncated[done].any()
    assert np.all(obs[done, 12] == 0.0)  # t / time_limit = 0: a start observation
    assert np.all(obs[done, 17:20] == 0.0)  # no previous action
    assert np.all(info["time"][done] == 0.0)
    assert np.all(env.unwrapped.batch.episode_steps()[done] == 0)


def test_reset_mask_resets_only_the_masked_riders():
    env = make(4)
    env.reset(seed=1)
    for s in range(3):
        before, *_ = env.step(actions(4, s))
    mask = np.array([True, False, True, False])
    obs, info = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[~mask], before[~mask])
    assert np.all(obs[mask, 12] == 0.0) and np.all(obs[~mask, 12] > 0.0)
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": [True, False]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"mask": mask})


def test_bad_actions_raise_value_error():
    env = make(2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[0.0, 0.0, 0.0], [0.0, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        env.unwrapped.batch.step(np.zeros(6))


def test_gymnasium_vector_wrappers():
    env = NormalizeReward(NormalizeObservation(RecordEpisodeStatistics(make(4, task="balance"))))
    env.reset(seed=2)
    episodes = 0
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(np.zeros((4, 3)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        if "episode" in info:
            episodes += int(info["_episode"].sum())
            assert np.all(info["episode"]["l"][info["_episode"]] > 0)
    assert episodes > 0


def test_render_gives_one_frame_per_rider():
    env = make(2, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2
    assert all(f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3 for f in frames)


def test_pickled_vector_env_continues_identically():
    env = make(3, num_threads=2)
    env.reset(seed=4)
    for s in range(5):
        env.step(actions(3, s))
    copy = pickle.loads(pickle.dumps(env))
    for s in range(5, 30):
        a = actions(3, s)
        np.testing.assert_array_equal(env.step(a)[0], copy.step(a)[0])


def test_riders_of_one_seed_start_differently():
    # One integer seed for the whole batch: each rider still draws its own speed and start.
    env = make(16, task="ride")
    obs, _ = env.reset(seed=3)
    omega_refs = obs[:, 9]
    assert len(np.unique(omega_refs)) >= 6, omega_refs
    assert len(np.unique(obs[:, 2])) == 16
    env.close()
