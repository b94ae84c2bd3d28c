"""Minari datasets (``python -m unirider.evaluation dataset``): written, read back by Minari,
the environment recovered with the same configuration, and the recorded actions replayed in it
to the same observations, rewards and episode ends."""

from __future__ import annotations

import json

import numpy as np
import pytest

minari = pytest.importorskip("minari")

import unirider  # noqa: E402
from unirider.evaluation import datasets  # noqa: E402
from unirider.evaluation.cli import main  # noqa: E402
from unirider.evaluation.policies import Policy, zero_action  # noqa: E402

SHORT = {"time_limit": 0.6}


def replay(dataset) -> int:
    """Replays every episode's actions in the recovered environment; returns the steps checked."""
    env = dataset.recover_environment()
    seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(dataset.episode_indices)]
    steps = 0
    for ep, seed in zip(dataset.iterate_episodes(), seeds, strict=True):
        obs, _ = env.reset(seed=int(seed))
        np.testing.assert_array_equal(obs, ep.observations[0])
        for k, action in enumerate(ep.actions):
            obs, reward, terminated, truncated, _ = env.step(action)
            np.testing.assert_array_equal(obs, ep.observations[k + 1], err_msg=f"episode {ep.id}, step {k}")
            assert (reward, terminated, truncated) == (ep.rewards[k], ep.terminations[k], ep.truncations[k])
            steps += 1
        assert terminated or truncated
    return steps


def test_a_dataset_round_trips_through_minari(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    out = tmp_path / "unirider" / "ride" / "medium-v0"
    argv = ["dataset", "--policy", "lqr", "--episodes", "4", "--seed", "4", "--config", json.dumps(SHORT),
            "--info", "cp", "--info", "termination", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    dataset = minari.load_dataset("unirider/ride/medium-v0")
    assert (dataset.total_episodes, dataset.storage.metadata["algorithm_name"]) == (4, "lqr")
    env = dataset.recover_environment()
    assert env.spec.id == unirider.ENV_ID
    assert env.unwrapped.batch.config["time_limit"] == SHORT["time_limit"]
    assert [m["seed"] for m in dataset.storage.get_episode_metadata(dataset.episode_indices)] == [4, 5, 6, 7]
    episodes = list(dataset.iterate_episodes())
    # The trim LQR loses seeds 5 and 7 within 0.6 s: their last info names why.
    assert [bool(ep.terminations[-1]) for ep in episodes] == [False, True, False, True]
    assert [int(ep.infos["termination"][-1]) > 0 for ep in episodes] == [False, True, False, True]
    assert episodes[1].infos["termination"].dtype == np.int64
    assert {k: len(v) for k, v in episodes[0].infos.items()} == {
        "cp": len(episodes[0]) + 1,
        "termination": len(episodes[0]) + 1,
    }
    assert replay(dataset) == dataset.total_steps
    assert main(argv) == 2  # an earlier dataset is refused unless --overwrite


def test_the_planner_and_random_datasets_replay_and_threads_change_nothing(tmp_path):
    for policy in ("mpc", "random"):
        one = datasets.write_dataset(
            policy, tmp_path / f"{policy}1", 2, config={"time_limit": 0.1}, num_threads=1, progress=False
        )
        two = datasets.write_dataset(
            policy, tmp_path / f"{policy}2", 2, config={"time_limit": 0.1}, num_threads=2, progress=False
        )
        assert one["id"] == f"unirider/ride/{'expert' if policy == 'mpc' else 'random'}-v0"
        a, b = (minari.MinariDataset(tmp_path / f"{policy}{n}" / "data") for n in (1, 2))
        assert replay(a) == a.total_steps == two["steps"]
        for x, y in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
            np.testing.assert_array_equal(x.actions, y.actions)


def test_bad_requests_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown info field"):
        datasets.write_dataset("lqr", tmp_path / "a", 1, info=["nope"], progress=False)
    with pytest.raises(ValueError, match="in-batch controller 'trim_lqr'"):
        datasets.policy_actor(Policy("residual", "trim_lqr", zero_action))
    with pytest.raises(ValueError, match="config controller='mpc'"):
        datasets.write_dataset("zero", tmp_path / "b", 1, config={"controller": "mpc"}, progress=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
