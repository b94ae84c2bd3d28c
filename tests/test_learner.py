"""The learner's plumbing: the training-time breakdown, CPU seconds in the evaluations, the
curves' time to pass the trim LQR, and the single-file PPO (tiny budgets, no timing assertions)."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from training import breakdown, curves
from training.train import TrainConfig, train

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"time_limit": 0.3}


@pytest.fixture(autouse=True)
def one_torch_thread():
    import torch

    torch.set_num_threads(1)


def tiny(**kw) -> TrainConfig:
    base = dict(timesteps=512, num_envs=4, n_steps=64, batch_size=128, n_epochs=1, eval_freq=256, eval_episodes=2,
                checkpoint_freq=256, env_config=SHORT, progress_bar=False)  # fmt: skip
    return TrainConfig(**{**base, **kw})


def test_the_breakdown_adds_up_and_leaves_sb3_as_it_was():
    from stable_baselines3 import PPO
    from unirider.sb3 import IwaseAstromVecEnv

    before = (IwaseAstromVecEnv.step_wait, PPO.train, PPO.collect_rollouts)
    result = breakdown.profile(tiny())
    assert (IwaseAstromVecEnv.step_wait, PPO.train, PPO.collect_rollouts) == before
    assert "step_wait" not in IwaseAstromVecEnv.__dict__ or IwaseAstromVecEnv.__dict__["step_wait"] is before[0]
    phases = {r["phase"]: r for r in result["phases"]}
    assert list(phases) == [key for key, _ in breakdown.PHASES]
    assert result["timesteps"] == 512
    for key in ("env", "policy", "sgd", "evaluation", "checkpoints", "buffer"):
        assert phases[key]["wall_s"] > 0, key
    # The exclusive phases add up to the whole learn (each nested one subtracted once).
    assert sum(r["wall_s"] for r in result["phases"]) == pytest.approx(result["wall_s"], rel=1e-6)
    assert min(r["wall_s"] for r in result["phases"]) > -1e-3
    assert "| **total** (512 steps" in breakdown.markdown(result)


def test_the_evaluations_record_cpu_seconds(tmp_path):
    record = train(tiny(out=str(tmp_path / "run"), checkpoint_freq=0))
    rows = [json.loads(line) for line in (tmp_path / "run" / "evaluations.jsonl").read_text().splitlines()]
    assert len(rows) >= 2
    cpu = [r["cpu_s"] for r in rows]
    assert all(c > 0 for c in cpu) and cpu == sorted(cpu)
    assert record["cpu_s"] > 0
    run = curves.read_run(tmp_path / "run")
    np.testing.assert_array_equal(run.cpu_s, cpu)


def run_of(name: str, survival, cpu=None) -> curves.Run:
    n = len(survival)
    steps = np.arange(1, n + 1) * 1000.0
    cpu_s = np.arange(1, n + 1) * 3.0 if cpu is None else np.array(cpu, float)
    group = curves.re.sub(r"-s\d+$", "", name)
    return curves.Run(name, group, steps, steps / 100, np.array(survival, float), np.zeros(n), {}, cpu_s)


def test_time_to_pass_is_the_first_evaluation_above_the_lqr():
    runs = [run_of("a-s0", [0.2, 0.84375, 0.9, 0.5, 1.0]), run_of("a-s1", [0.9, 0.95]), run_of("a-s2", [0.1, 0.2])]
    assert runs[0].first_pass(0.84375) == 2  # equal to the LQR is not above it
    assert runs[2].first_pass(0.84375) is None
    lines = curves.pass_lines(runs, 0.84375)
    assert lines[0] == (
        "a-s0: above the trim LQR (0.844) at 3000 steps, 30 s wall, 9 s CPU; peak 1.00, lowest after it 1.00, last 1.00"
    )
    assert lines[2].startswith("a-s2: never above the trim LQR")
    # The median of three seeds counts the one that never passes as infinitely late.
    assert lines[3] == "a: median over 3 seed(s) (2 passing): 3000 steps, 30 s wall, 9 s CPU"
    collapse = curves.pass_lines([run_of("b-s0", [0.9, 1.0, 0.6, 0.7])], 0.84375)[0]
    assert collapse.endswith("peak 1.00, lowest after it 0.60, last 0.70")


# --- the single-file PPO (examples/ppo_vector.py) ---


@pytest.fixture(scope="module")
def ppo_vector():
    spec = importlib.util.spec_from_file_location("ppo_vector", ROOT / "examples" / "ppo_vector.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (its dataclass looks its module up there)
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def test_gae_masks_the_reset_steps_and_bootstraps_only_truncations(ppo_vector):
    args = ppo_vector.Args(gamma=0.5, gae_lambda=1.0)
    # One rider, five steps: step 1 is terminated, step 2 only resets it, step 4 is truncated.
    rewards = np.array([[1.0], [1.0], [0.0], [1.0], [1.0]], np.float32)
    values = np.array([[10.0], [10.0], [4.0], [10.0], [10.0]], np.float32)
    terminated = np.array([[0], [1], [0], [0], [0]], bool)
    truncated = np.array([[0], [0], [0], [0], [1]], bool)
    resetting = np.array([[0], [0], [1], [0], [0]], bool)
    adv = ppo_vector.gae(rewards, values, np.array([8.0], np.float32), terminated, truncated, resetting, args)
    assert adv[4, 0] == pytest.approx(1 + 0.5 * 8 - 10)  # truncated: the last observation's value
    assert adv[3, 0] == pytest.approx(1 + 0.5 * 10 - 10 + 0.5 * adv[4, 0])
    assert adv[2, 0] == 0.0  # the reset step: no advantage
    assert adv[1, 0] == pytest.approx(1 - 10)  # terminated: nothing after it, not the reset's value
    assert adv[0, 0] == pytest.approx(1 + 0.5 * 10 - 10 + 0.5 * adv[1, 0])


def test_the_running_normaliser_matches_the_whole_stream(ppo_vector):
    x = np.random.default_rng(0).normal(3.0, 2.0, size=(300, 4))
    rms = ppo_vector.RunningMeanStd((4,))
    for chunk in np.array_split(x, 7):
        rms.update(chunk)
    np.testing.assert_allclose(rms.mean, x.mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(rms.var, x.var(axis=0), rtol=1e-3)


def test_the_single_file_ppo_trains_saves_and_is_evaluated(ppo_vector, tmp_path, capsys):
    import torch

    out = tmp_path / "pv"
    argv = ["--total-steps", "600", "--num-envs", "8", "--num-steps", "25", "--num-minibatches", "2",
            "--update-epochs", "2", "--eval-freq", "300", "--eval-episodes", "2", "--test-episodes", "3",
            "--out", str(out)]  # fmt: skip
    torch.manual_seed(0)
    initial = ppo_vector.Agent(20, 3, 64, -1.5).state_dict()
    assert ppo_vector.main(argv) == 0
    assert {p.name for p in out.iterdir()} == {
        "config.json",
        "evaluations.jsonl",
        "agent.pt",
        "test.json",
        "manifest.json",
    }
    rows = [json.loads(line) for line in (out / "evaluations.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and rows[-1]["timesteps"] >= 600 - 8
    assert all(np.isfinite([r["v_loss"], r["pg_loss"], r["cpu_s"]]).all() for r in rows)
    saved = torch.load(out / "agent.pt", weights_only=False)
    moved = [k for k in initial if not torch.equal(initial[k], saved["state_dict"][k])]
    assert "actor.4.weight" in moved and "critic.4.weight" in moved  # the updates changed both heads
    test = json.loads((out / "test.json").read_text())
    assert test["episodes"] == 3 and 0.0 <= test["survival_rate"] <= 1.0 and len(test["survival_ci95"]) == 2
    run = curves.read_run(out)  # training.curves reads it like a training.train run
    assert run.steps[-1] == rows[-1]["timesteps"]
    assert "test survival" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        ppo_vector.parse_args(["--num-envs", "0"])


def test_a_linear_learning_rate_reads_from_the_zoos_lin_and_decays_to_zero(tmp_path):
    from training import zoo
    from training.train import learning_rate, parse_args

    (tmp_path / "ppo.yml").write_text("ride:\n  learning_rate: lin_2e-3\n")
    fields = zoo.load("ppo", "ride", folder=tmp_path)
    assert fields == {"learning_rate": 2e-3, "lr_schedule": "linear"}
    schedule = learning_rate(TrainConfig(**fields))
    assert (schedule(1.0), schedule(0.25), schedule(0.0)) == pytest.approx((2e-3, 5e-4, 0.0))
    assert learning_rate(TrainConfig(learning_rate=1e-3)) == 1e-3
    (tmp_path / "ppo.yml").write_text("ride:\n  learning_rate: exp_2e-3\n")
    with pytest.raises(ValueError, match="'lin_<rate>', got 'exp_2e-3'"):
        zoo.load("ppo", "ride", folder=tmp_path)
    with pytest.raises(SystemExit):
        parse_args(["--lr-schedule", "cosine"])
