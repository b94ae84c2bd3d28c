"""Evaluation, training, figures and the paper's scenario on tiny budgets (no timing assertions)."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import unirider
from unirider.evaluation import cli as evaluate
from unirider.evaluation import figures
from unirider.evaluation.metrics import episode_metrics
from unirider.evaluation.policies import baseline
from unirider.evaluation.rollouts import run_episodes
from unirider.evaluation.streams import TEST_SEED

from training import main, paper
from training.train import TrainConfig, train

SHORT = {"time_limit": 0.3}


@pytest.fixture(autouse=True)
def one_torch_thread():
    import torch

    torch.set_num_threads(1)


def test_same_episodes_whatever_the_batch():
    # Episode i depends on (seed, i) only: a batch of 3, a batch of 2 and episode 1 alone agree.
    three = run_episodes(baseline("zero"), episodes=3, config=SHORT)
    two = run_episodes(baseline("zero"), episodes=2, num_threads=1, config=SHORT)
    alone = run_episodes(baseline("zero"), episodes=1, first=1, config=SHORT)[0]
    for a, b in zip(three[:2], two, strict=True):  # the first two of three are the two
        np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(three[1].states, alone.states)
    # ... and the episodes differ from each other (their reference speeds too, here).
    assert len({round(e.col("omega_ref")[0], 6) for e in three}) > 1
    assert not np.array_equal(three[0].states[0], three[2].states[0])


def test_episode_metrics_of_a_baseline():
    model = unirider.Model()
    ep = run_episodes(baseline("lqr"), episodes=1, config=SHORT)[0]
    assert ep.truncated and not ep.terminated and ep.steps == 30
    m = episode_metrics(model, ep)
    assert m["survived"] and m["length_s"] == pytest.approx(0.3)
    assert m["work_abs_J"] >= abs(m["work_net_J"]) >= 0
    assert 0 <= m["mean_abs_theta_s"] <= m["max_abs_theta_s"] < 0.5
    assert m["peak_abs_tau_b"] <= 150 + 1e-9


def test_evaluate_cli_writes_summary_csv_and_table(tmp_path, capsys):
    out = tmp_path / "results"
    args = ["--policy", "lqr", "--policy", "split-lqr", "--episodes", "3", "--out", str(out)]
    assert evaluate.main([*args, "--config", json.dumps(SHORT), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"lqr", "split-lqr"}
    for s in summary.values():
        for key in ("survival_rate", "mean_length_s", "mean_abs_theta_s", "crossings_per_s", "pedal_violations"):
            assert key in s
        assert s["episodes"] == 3
    # The paper's split LQR falls within a few control steps (spec §8.1); the trim LQR rides.
    assert summary["split-lqr"]["mean_length_s"] < summary["lqr"]["mean_length_s"]
    rows = (out / "episodes_lqr.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("episode,seed,policy")
    table = capsys.readouterr().out
    assert "| lqr |" in table and "| split-lqr |" in table


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_train_then_evaluate_the_agent(tmp_path, algo):
    cfg = TrainConfig(
        algo=algo,
        residual="lqr" if algo == "ppo" else "none",
        timesteps=128,
        num_envs=2,
        num_threads=1,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        learning_starts=16,
        buffer_size=1000,
        sac_batch_size=16,
        eval_freq=64,
        eval_episodes=2,
        checkpoint_freq=64,
        env_config=SHORT,
        out=str(tmp_path / "run"),
        progress_bar=False,
    )
    record = train(cfg)
    run = tmp_path / "run"
    for name in ("model.zip", "model.vecnormalize.pkl", "best_model.zip", "config.json", "evaluations.jsonl"):
        assert (run / name).is_file(), name
    assert list(run.glob("ckpt_*.zip"))
    saved = json.loads((run / "config.json").read_text())
    assert saved["algo"] == algo and saved["timesteps_done"] >= 128 and "versions" in saved
    assert record["final_eval"]["timesteps"] >= 128
    summary = evaluate.evaluate(
        [str(run / "model.zip")], episodes=2, out=tmp_path / "eval", config=SHORT, progress=False, quiet=True
    )
    (s,) = summary.values()
    assert s["episodes"] == 2 and 0 <= s["survival_rate"] <= 1


def test_figures_and_animation(tmp_path):
    written = figures.make_figures("lqr", out=tmp_path, seconds=0.2, animation="gif", fps=20, config=SHORT)
    for p in written["figures"] + [written["animation"]]:
        assert (tmp_path / p.split("/")[-1]).stat().st_size > 1000, p
    assert len(written["figures"]) == 6
    data = np.load(tmp_path / "episode.npz")
    assert data["states"].shape[1] == 8


def test_paper_scenario(tmp_path):
    results = paper.run_paper(tmp_path, time_limit=0.2, figures=False, quiet=True)
    assert {"split-lqr-clip", "lqr-clip", "split-lqr-project", "lqr-project"} <= set(results)
    for f in results.values():
        for key in ("upright", "tau_t_positive", "f_positive", "corr_mbp_w_mbp_h", "crossings_per_s"):
            assert key in f
    assert "fine_corr_mbp_w_mbp_h" in results["split-lqr-clip"]
    assert (tmp_path / "paper.md").read_text().startswith("| run |")
    # The orbit LQR with stronger thighs rides the 10π orbit from its own start (10 s in
    # docs/results.md; here the run's 0.2 s) and not from the paper's.
    assert results["orbit-lqr-from-orbit-project"]["upright"]
    assert results["orbit-lqr-from-orbit-project"]["start"] == "orbit"
    assert not results["orbit-lqr-project"]["upright"]
    # Fig. 16's question as a distribution: how far MBP is from CP, step by step.
    gap = results["orbit-lqr-from-orbit-project"]
    assert 0 < gap["median_abs_mbp_minus_cp"] <= gap["p90_abs_mbp_minus_cp"]


def test_main_tiny(tmp_path):
    args = ["--out", str(tmp_path), "--episodes", "2", "--timesteps", "64", "--num-envs", "2", "--num-threads", "1"]
    assert main.main([*args, "--time-limit", "0.2", "--seconds", "0.1", "--animation", "gif", "--no-progress"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {"trim_lqr", "split_lqr"} <= set(summary) and len(summary) == 3  # the main job names them as the core does
    assert (tmp_path / "figures" / "agent" / "animation.gif").is_file()
    assert (tmp_path / "paper" / "paper.json").is_file()
    assert TEST_SEED == json.loads((tmp_path / "evaluation.json").read_text())["seed"]
