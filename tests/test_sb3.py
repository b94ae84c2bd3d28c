"""The native SB3 VecEnv: same-step autoreset semantics, the VecEnv protocol, PPO and SAC."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize  # noqa: E402
from unirider import ENV_ID  # noqa: E402
from unirider.sb3 import IwaseAstromVecEnv, make_vec_env  # noqa: E402


def test_same_step_autoreset_matches_the_next_step_vector_env():
    """Same seeds, same actions: SB3's terminal_observation is the Gymnasium env's last
    observation of the episode, and SB3's returned observation its next start."""
    n = 3
    sb3 = make_vec_env(n, task="balance", seed=21, num_threads=2)
    gym_env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", task="balance")
    np.testing.assert_array_equal(sb3.reset(), gym_env.reset(seed=21)[0])
    zero = np.zeros((n, 3), np.float32)
    checked = 0
    for _ in range(300):
        obs, rewards, dones, infos = sb3.step(zero)
        g_obs, g_rew, g_term, g_trunc, _ = gym_env.step(zero)
        np.testing.assert_allclose(rewards, g_rew, rtol=1e-6)
        np.testing.assert_array_equal(dones, g_term | g_trunc)
        for i in np.flatnonzero(dones):
            np.testing.assert_array_equal(infos[i]["terminal_observation"], g_obs[i])
            assert infos[i]["TimeLimit.truncated"] == bool(g_trunc[i] and not g_term[i])
            checked += 1
        np.testing.assert_array_equal(obs[~dones], g_obs[~dones])
        if dones.any():
            g_obs, g_rew, *_ = gym_env.step(zero)  # the Gymnasium env resets one step later
            np.testing.assert_array_equal(obs[dones], g_obs[dones])
            assert np.all(g_rew[dones] == 0.0)
            break
    assert checked > 0


def test_time_limit_truncation_is_flagged():
    venv = make_vec_env(2, seed=0, controller="trim_lqr", time_limit=0.05, config={"speed_min": 1.0, "speed_max": 1.0})
    venv.reset()
    for _ in range(5):
        obs, _, dones, infos = venv.step(np.zeros((2, 3), np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"][12] == pytest.approx(1.0) for info in infos)
    assert np.all(obs[:, 12] == 0.0)


def test_vec_env_protocol():
    venv = make_vec_env(4, task="ride", seed=1, num_threads=2, render_mode="rgb_array")
    assert isinstance(venv, VecEnv)
    venv.reset()
    assert venv.get_attr("render_mode") == ["rgb_array"] * 4
    assert venv.get_attr("task", indices=[0, 2]) == ["ride", "ride"]
    omegas = venv.get_attr("omega_ref")
    assert len(omegas) == 4 and all(2.0 < w < 7.0 for w in omegas)
    assert np.asarray(venv.get_attr("state", indices=1)[0]).shape == (8,)
    venv.set_attr("full_info", False)
    assert venv.get_attr("full_info") == [False] * 4
    _, _, _, infos = venv.step(np.zeros((4, 3), np.float32))
    assert infos[0] == {} and "cp" in venv.last_info
    venv.set_attr("full_info", True)
    _, _, _, infos = venv.step(np.zeros((4, 3), np.float32))
    assert {"cp", "mbp", "f_saddle", "pedal_force_L", "crossing", "action_altered"} <= set(infos[0])
    assert venv.env_is_wrapped(Monitor) == [False] * 4
    assert venv.env_method("render", indices=[3])[0].shape[2] == 3
    assert venv.seed(7) == [7, 8, 9, 10]
    first = venv.reset()
    venv.seed(7)
    np.testing.assert_array_equal(venv.reset(), first)
    image = venv.render()
    assert image.dtype == np.uint8 and image.ndim == 3
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((4, 3), np.nan, np.float32))
    venv.close()


def test_pickled_vec_env_continues_identically():
    venv = make_vec_env(2, seed=3)
    venv.reset()
    venv.step(np.zeros((2, 3), np.float32))
    copy = pickle.loads(pickle.dumps(venv))
    for _ in range(10):
        a = np.full((2, 3), 0.03, np.float32)
        np.testing.assert_array_equal(venv.step(a)[0], copy.step(a)[0])


def test_ppo_trains_on_the_vec_env_directly():
    venv = make_vec_env(8, task="balance", seed=0, num_threads=2)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (8, 3)


def test_sac_trains_under_vec_monitor_and_vec_normalize():
    venv = VecNormalize(VecMonitor(make_vec_env(4, task="balance", seed=0, num_threads=2)))
    model = SAC(
        "MlpPolicy",
        venv,
        learning_starts=32,
        batch_size=32,
        buffer_size=1000,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [32, 32]},
    )
    model.learn(200)
    assert model.num_timesteps >= 200


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        IwaseAstromVecEnv(0)
    with pytest.raises(ValueError, match="render_mode"):
        IwaseAstromVecEnv(2, render_mode="ascii")


def same_info(a: dict, b: dict) -> bool:
    """Same keys in the same order, same types, same values (NaN equal to NaN)."""
    if list(a) != list(b):
        return False
    return all(type(a[k]) is type(b[k]) and (a[k] == b[k] or (a[k] != a[k] and b[k] != b[k])) for k in a)


def test_lazy_step_infos_are_the_eager_dicts():
    """StepInfo, filled on use, equals the core's eager per-rider dicts entry by entry (values
    and Python types), whether read one key at a time or whole; episode-end entries come after
    the step's, as before; copies and pickles are plain dicts."""
    import copy
    import json

    from unirider.env import INFO_NAMES
    from unirider.sb3 import StepInfo

    venv = make_vec_env(6, task="balance", seed=5, num_threads=2)
    venv.reset()
    seen_done = False
    for step in range(200):
        _, _, dones, infos = venv.step(np.full((6, 3), 0.6 * np.sin(step), np.float32))
        eager = venv.batch.info_dicts()
        for i, (lazy, want) in enumerate(zip(infos, eager, strict=True)):
            assert isinstance(lazy, dict) and type(lazy) is StepInfo
            assert lazy.get("episode") is None and "episode" not in lazy and "cp" in lazy
            assert lazy.get("is_success", "absent") == "absent"
            for name in INFO_NAMES[::7]:  # single entries, before any fill
                assert same_info({name: lazy[name]}, {name: want[name]})
            if dones[i]:
                seen_done = True
                assert list(lazy)[: len(INFO_NAMES)] == list(INFO_NAMES)
                assert list(lazy)[len(INFO_NAMES) :] == [
                    "terminal_observation",
                    "TimeLimit.truncated",
                    "termination_reason",
                ]
                assert same_info({k: lazy[k] for k in INFO_NAMES}, want)
                continue
            assert same_info(lazy, want)
            if not any(v != v for v in want.values()):  # == itself (NaN is never equal)
                assert lazy == want and want == lazy and not (lazy != want)
        if seen_done and step > 20:
            break
    assert seen_done
    lazy = StepInfo.of_step(venv.batch.info.copy())[0]
    plain = pickle.loads(pickle.dumps(lazy))
    assert type(plain) is dict and same_info(plain, venv.batch.info_dicts()[0])
    for other in (copy.copy(lazy), copy.deepcopy(lazy), lazy.copy(), dict(lazy), {**lazy}):
        assert type(other) is dict and same_info(other, plain)
    text = json.dumps(StepInfo.of_step(venv.batch.info.copy())[1])
    assert text == json.dumps(venv.batch.info_dicts()[1])
    lazy = StepInfo.of_step(venv.batch.info.copy())[2]
    lazy["episode"] = {"r": 1.0}  # what VecMonitor adds: the step's entries stay first
    lazy["speed"] = -1.0  # set before the fill: it wins, in its place
    assert list(lazy)[-1] == "episode" and len(lazy) == len(INFO_NAMES) + 1
    assert list(lazy).index("speed") == INFO_NAMES.index("speed") and lazy["speed"] == -1.0
    assert lazy.pop("cp") == venv.batch.info_dicts()[2]["cp"] and "cp" not in lazy


def test_vec_monitor_and_vec_normalize_see_the_episode_end_entries():
    venv = VecNormalize(VecMonitor(make_vec_env(4, task="balance", seed=2)))
    venv.reset()
    ended = 0
    for step in range(300):
        _, _, dones, infos = venv.step(np.full((4, 3), 0.8 * np.sign(np.sin(step / 3)), np.float32))
        for i in np.flatnonzero(dones):
            info = infos[i]
            assert {"episode", "terminal_observation", "TimeLimit.truncated", "cp"} <= set(info)
            assert info["episode"]["l"] >= 1 and info["terminal_observation"].shape == (
                venv.observation_space.shape[0],
            )
            ended += 1
        if ended >= 2:
            break
    assert ended >= 2
