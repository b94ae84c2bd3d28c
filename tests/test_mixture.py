"""One policy for every task (``training.mixture``, ``unirider.sb3.MixtureVecEnv``): the riders
split by the mixture, the batches side by side as one VecEnv seeded as SB3 seeds any VecEnv,
training bodies that are never the suite's held-out ones, a training run of ``--task suite``
and its packaging as an agent whose card covers every task."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from unirider._core import Batch  # noqa: E402
from unirider.evaluation.ceiling import DEFAULT_BODY_TASKS, SUITE_BODIES, SUITE_TASKS, task_config  # noqa: E402
from unirider.sb3 import MixtureVecEnv, make_vec_env  # noqa: E402

from training import mixture  # noqa: E402
from training.package_agent import package, task_entries  # noqa: E402
from training.train import TrainConfig, parse_args, train  # noqa: E402

#: A small body grid and short episodes: a test's batches are prepared and ridden in seconds.
SMALL = {"bodies": {"height": [1.5, 1.7], "mass": [60, 80], "height_step": 0.2, "mass_step": 20}, "time_limit": 0.3}


def grid(lo: float, hi: float, step: float) -> list[float]:
    n = int(round((hi - lo) / step))
    return [round(lo + k * step, 6) for k in range(n + 1)]


def test_the_riders_are_split_by_the_mixture():
    assert mixture.riders(mixture.EQUAL, 256) == {"balance": 52, "ride": 51, "push": 51, "track": 51, "cruise": 51}
    assert mixture.riders({"ride": 3, "track": 1}, 8) == {"ride": 6, "track": 2}
    assert mixture.riders({"ride": 1000, "balance": 1}, 4) == {"balance": 1, "ride": 3}  # one rider at least
    with pytest.raises(ValueError, match=r"unknown tasks \['paper'\]"):
        mixture.riders({"paper": 1}, 4)
    with pytest.raises(ValueError, match="weight of ride must be a positive finite number, got 0"):
        mixture.riders({"ride": 0}, 4)
    with pytest.raises(ValueError, match="3 riders cannot ride 5 tasks"):
        mixture.riders(mixture.EQUAL, 3)


def test_the_training_bodies_are_never_the_held_out_ones():
    heights = grid(*mixture.TRAINING_BODIES["height"], mixture.TRAINING_BODIES["height_step"])
    masses = grid(*mixture.TRAINING_BODIES["mass"], mixture.TRAINING_BODIES["mass_step"])
    held_heights = grid(*SUITE_BODIES["height"], SUITE_BODIES["height_step"])
    held_masses = grid(*SUITE_BODIES["mass"], SUITE_BODIES["mass_step"])
    assert len(heights) == len(masses) == 9 and len(held_heights) == len(held_masses) == 6
    assert not set(heights) & set(held_heights) and not set(masses) & set(held_masses)
    # And the batch draws exactly that grid (the riders' reported bodies).
    b = Batch(64, "ride", seed=0, config={"bodies": mixture.TRAINING_BODIES})
    b.reset(seed=0)
    b.step(np.zeros((64, 3)))
    col = list(Batch.info_names).index
    assert {round(h, 6) for h in b.info[:, col("height")]} <= set(heights)
    assert {round(m, 6) for m in b.info[:, col("mass")]} <= set(masses)
    for task in SUITE_TASKS:
        assert ("bodies" in mixture.task_config(task)) == (task not in DEFAULT_BODY_TASKS)


def test_a_mixture_is_its_parts_side_by_side_seeded_as_sb3_seeds_one_vecenv():
    parts = [make_vec_env(2, "balance", config={"time_limit": 0.05}), make_vec_env(3, "ride", config=SMALL)]
    venv = MixtureVecEnv(parts)
    assert venv.num_envs == 5 and venv.get_attr("task") == ["balance"] * 2 + ["ride"] * 3
    # The observation box holds every part's (balance's ω_ref is 0, ride's up to 1.5 m/s).
    for p in parts:
        assert np.all(venv.observation_space.low <= p.observation_space.low)
        assert np.all(venv.observation_space.high >= p.observation_space.high)
    venv.seed(7)
    obs = venv.reset()
    same = {"autoreset": "same_step"}
    alone = [Batch(2, "balance", config={"time_limit": 0.05}, **same), Batch(3, "ride", config=SMALL, **same)]
    alone[0].reset(seed=[7, 8])
    alone[1].reset(seed=[9, 10, 11])
    np.testing.assert_array_equal(obs, np.concatenate([alone[0].obs, alone[1].obs]))
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(40):
        actions = rng.uniform(-0.05, 0.05, (5, 3)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        alone[0].step(actions[:2].astype(np.float64))
        alone[1].step(actions[2:].astype(np.float64))
        np.testing.assert_array_equal(rewards, np.concatenate([b.rewards for b in alone]).astype(np.float32))
        ended += int(dones.sum())
        for i in np.flatnonzero(dones):
            assert "terminal_observation" in infos[i]
    assert ended >= 2  # the balance riders' 0.05 s episodes ended and were reset in the same step
    np.testing.assert_array_equal(venv.get_attr("omega_ref"), np.concatenate([p.batch.omega_refs() for p in parts]))
    with pytest.raises(ValueError, match="parts observe different sizes"):
        MixtureVecEnv([parts[0], make_vec_env(1, "ride", config={"actuator": "muscle"})])


def suite_config(tmp_path, **kw):
    return TrainConfig(
        task="suite",
        timesteps=160,
        num_envs=5,
        num_threads=1,
        n_steps=32,
        batch_size=40,
        n_epochs=1,
        eval_freq=80,
        eval_episodes=2,
        checkpoint_freq=0,
        env_config={
            **{t: SMALL for t in SUITE_TASKS},
            "push": {**SMALL, "push_start": 0.1},
            "cruise": {"time_limit": 0.3},
        },
        out=str(tmp_path / "run"),
        progress_bar=False,
        **kw,
    )


def test_train_suite_rides_every_task_and_validates_each(tmp_path):
    record = train(suite_config(tmp_path))
    run = tmp_path / "run"
    rows = [json.loads(line) for line in (run / "evaluations.jsonl").read_text().splitlines()]
    assert len(rows) >= 2
    for row in rows:
        for task in SUITE_TASKS:
            assert 0 <= row[f"success_{task}"] <= row[f"survival_{task}"] <= 1
        assert row["mean_success"] == pytest.approx(np.mean([row[f"success_{t}"] for t in SUITE_TASKS]))
    saved = json.loads((run / "config.json").read_text())
    assert set(saved["env_effective_config"]) == set(SUITE_TASKS)
    assert saved["env_effective_config"]["ride"]["bodies"]["height"] == [1.5, 1.7]  # the override won
    assert (
        "bodies" not in saved["env_effective_config"]["cruise"] or not saved["env_effective_config"]["cruise"]["bodies"]
    )
    assert record["final_eval"]["timesteps"] >= 160
    # Packaged: the card reports every task on its held-out test configuration.
    out = tmp_path / "agent"
    results = package(run, "ppo-suite-test", out, episodes=2, num_threads=1)
    entries = task_entries(results)
    assert list(entries) == list(SUITE_TASKS) and results["n_eval_episodes"] == 10
    for task, entry in entries.items():
        assert entry["config"] == task_config(task) and entry["summary"]["episodes"] == 2
    card = (out / "README.md").read_text()
    for task in SUITE_TASKS:
        assert f"Reproduce ({task}): `python -m unirider.evaluation --policy agent:ppo-suite-test --task {task}" in card
    assert json.loads((out / "results.json").read_text())["task"] == "suite"
    # The learning curves draw one panel per task, with the trim LQR on the same validation episodes.
    from training import curves

    assert curves.main([str(run), "--baselines", "trim_lqr", "--out", str(tmp_path / "curves.png")]) == 0
    assert (tmp_path / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(curves.read_run(run).success) == {*SUITE_TASKS, "mean"}


def test_the_suite_takes_its_shipped_defaults_and_refuses_a_bad_mixture(capsys):
    cfg = parse_args(["--task", "suite"])
    assert cfg.mixture == mixture.EQUAL and cfg.num_envs == 256 and cfg.eval_episodes == 16
    assert parse_args(["--task", "suite", "--mixture", '{"ride": 1, "track": 2}']).mixture == {"ride": 1, "track": 2}
    with pytest.raises(SystemExit):
        parse_args(["--task", "suite", "--mixture", '{"paper": 1}'])
    assert "unknown tasks ['paper']" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--task", "suite", "--env-config", '{"time_limit": 5}'])
    assert "['time_limit'] are not tasks of the mixture" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--task", "suite", "--env-config", '{"ride": {"nope": 1}}'])
    assert "ride: " in capsys.readouterr().err
