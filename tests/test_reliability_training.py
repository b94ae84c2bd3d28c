"""Reliability of the training CLIs (issue 8): runs are written atomically and never over an
earlier one by accident, bad numbers are refused by argparse, evaluation writes all of its files
or none, errors are messages, roll-outs take memory for the steps actually taken, and agent
folders (pickles: code) are loaded only when they match the manifest ``train`` wrote."""

import hashlib
import json
import os
import pickle
import shutil
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from unirider.evaluation import cli as evaluate
from unirider.evaluation import figures
from unirider.evaluation.agents import UntrustedAgentError, load_agent
from unirider.evaluation.outputs import MANIFEST, replace_folder
from unirider.evaluation.policies import Policy, baseline
from unirider.evaluation.rollouts import run_episodes

from training import main, paper
from training import train as train_cli
from training.train import TrainConfig, train

SHORT = {"time_limit": 0.2}
TINY = [
    "--timesteps", "64", "--num-envs", "2", "--num-threads", "1", "--n-steps", "32", "--batch-size", "32",
    "--n-epochs", "1", "--eval-freq", "32", "--eval-episodes", "1", "--checkpoint-freq", "32",
    "--residual", "lqr", "--env-config", json.dumps(SHORT), "--no-progress",
]  # fmt: skip


@pytest.fixture(autouse=True)
def one_torch_thread():
    import torch

    torch.set_num_threads(1)


def cli(entry, argv, capsys) -> tuple[int, str]:
    """(exit code, stderr) of a CLI's ``main(argv)``, whether it returns or argparse exits."""
    try:
        code = entry(argv)
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def fake_run(folder: Path) -> dict[str, bytes]:
    """An earlier run's folder (contents that no new run would write)."""
    folder.mkdir(parents=True)
    (folder / "model.zip").write_bytes(b"the old model")
    (folder / "config.json").write_text('{"algo": "ppo", "note": "old"}\n')
    (folder / "evaluations.jsonl").write_text('{"timesteps": 1}\n')
    return snapshot(folder)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A tiny residual PPO run, trained with ``--overwrite`` over a stale folder."""
    run = tmp_path_factory.mktemp("trained") / "run"
    run.mkdir()
    (run / "stale.txt").write_text("from an earlier run")
    assert train_cli.main([*TINY, "--out", str(run), "--overwrite"]) == 0
    return run


# --- 1. training into an existing --out --------------------------------------------------------


def test_train_refuses_an_existing_run_and_leaves_it_alone(tmp_path, capsys):
    run = tmp_path / "run"
    before = fake_run(run)
    code, err = cli(train_cli.main, [*TINY, "--out", str(run)], capsys)
    assert code == 2
    assert str(run) in err and "--overwrite" in err and "another --out" in err
    assert snapshot(run) == before


def test_an_interrupted_overwrite_keeps_the_old_run(tmp_path, monkeypatch):
    from stable_baselines3.common.callbacks import BaseCallback

    run = tmp_path / "run"
    before = fake_run(run)
    seen: list[Path] = []

    class Interrupt(BaseCallback):
        def _on_step(self) -> bool:
            raise KeyboardInterrupt

    def callbacks(cfg, work):
        seen.append(work)
        assert (work / "config.json").is_file()  # the new run has started writing
        return Interrupt(), Interrupt()

    monkeypatch.setattr(train_cli, "make_callbacks", callbacks)
    cfg = train_cli.parse_args([*TINY, "--out", str(run), "--overwrite"])
    with pytest.raises(KeyboardInterrupt):
        train(cfg)
    assert seen and seen[0] != run
    assert snapshot(run) == before
    assert sorted(tmp_path.iterdir()) == [run]  # no temporary folder left behind


def test_overwrite_replaces_the_old_run_when_done(trained):
    assert not (trained / "stale.txt").exists()
    for name in ("model.zip", "model.vecnormalize.pkl", "best_model.zip", "config.json", "evaluations.jsonl", MANIFEST):
        assert (trained / name).is_file(), name
    config = json.loads((trained / "config.json").read_text())
    assert config["out"] == str(trained) and config["name"] == "run" and config["timesteps_done"] >= 64
    assert [p.name for p in trained.parent.iterdir()] == ["run"]


# --- 2. bad numbers ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, flag, bound",
    [
        (["--timesteps", "0"], "--timesteps", ">= 1, got 0"),
        (["--timesteps", "-5"], "--timesteps", ">= 1, got -5"),
        (["--num-envs", "0"], "--num-envs", ">= 1, got 0"),
        (["--num-threads", "0"], "--num-threads", ">= 1, got 0"),
        (["--eval-episodes", "0"], "--eval-episodes", ">= 1 when evaluating"),
        (["--n-steps", "0"], "--n-steps", ">= 1, got 0"),
        (["--seed", "-1"], "--seed", ">= 0, got -1"),
        (["--learning-rate", "0"], "--learning-rate", "positive"),
        (["--action-scale", "-1"], "--action-scale", "positive"),
    ],
)
def test_train_refuses_bad_numbers(args, flag, bound, capsys):
    with pytest.raises(SystemExit) as e:
        train_cli.parse_args(args)
    err = capsys.readouterr().err
    assert e.value.code == 2 and f"argument {flag}: " in err and bound in err


def test_train_refuses_a_bad_env_config_before_training(capsys):
    with pytest.raises(SystemExit) as e:
        train_cli.parse_args(["--env-config", '{"nosuch_option": 1}'])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "argument --env-config: " in err and "nosuch_option" in err


def test_train_api_refuses_zero_timesteps():
    with pytest.raises(ValueError, match=r"timesteps must be >= 1, got 0"):
        train(TrainConfig(timesteps=0, out="unused"))


# --- 3. evaluation writes all of its files or none -----------------------------------------------


def evaluate_args(out: Path, *policies: str) -> list[str]:
    flags = [a for p in policies for a in ("--policy", p)]
    return [*flags, "--episodes", "2", "--out", str(out), "--config", json.dumps(SHORT), "--no-progress"]


def test_evaluate_refuses_an_earlier_evaluation_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "results"
    assert evaluate.main(evaluate_args(out, "lqr")) == 0
    (out / "notes.txt").write_text("mine")
    before = snapshot(out)
    code, err = cli(evaluate.main, evaluate_args(out, "split-lqr"), capsys)
    assert code == 2 and str(out) in err and "--overwrite" in err
    assert snapshot(out) == before
    assert evaluate.main([*evaluate_args(out, "split-lqr"), "--overwrite"]) == 0
    assert set(json.loads((out / "summary.json").read_text())) == {"split-lqr"}
    # The earlier evaluation's CSV went with it; files evaluate did not write stay.
    assert sorted(p.name for p in out.iterdir()) == [
        "episodes_split-lqr.csv", "evaluation.json", "notes.txt", "summary.json", "summary.md",
    ]  # fmt: skip
    assert sorted(tmp_path.iterdir()) == [out]


def broken(name: str = "broken") -> Policy:
    def act(obs: np.ndarray) -> np.ndarray:
        raise RuntimeError("the policy failed")

    return Policy(name, None, act)


def test_a_failing_policy_leaves_earlier_results_untouched(tmp_path):
    out = tmp_path / "results"
    assert evaluate.main(evaluate_args(out, "lqr", "zero")) == 0
    before = snapshot(out)
    with pytest.raises(RuntimeError, match="the policy failed"):
        evaluate.evaluate(
            ["split-lqr", broken()], episodes=2, out=out, config=SHORT, progress=False, quiet=True, overwrite=True
        )
    assert snapshot(out) == before
    fresh = tmp_path / "fresh"
    with pytest.raises(RuntimeError):
        evaluate.evaluate(["lqr", broken()], episodes=2, out=fresh, config=SHORT, progress=False, quiet=True)
    assert not fresh.exists()
    assert sorted(tmp_path.iterdir()) == [out]


def failing_replace(monkeypatch, fails: Callable[[Path, Path], bool]) -> None:
    """Makes ``os.replace(src, dst)`` raise where ``fails(src, dst)``."""
    real = os.replace

    def replace(src, dst):
        if fails(Path(src), Path(dst)):
            raise OSError(f"disk trouble moving {src}")
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)


def test_a_failure_while_moving_the_files_in_puts_the_old_ones_back(tmp_path, monkeypatch):
    out = tmp_path / "results"
    assert evaluate.main(evaluate_args(out, "lqr")) == 0
    before = snapshot(out)
    failing_replace(monkeypatch, lambda src, dst: dst == out / "summary.json" and src.parent.name != ".previous")
    with pytest.raises(OSError, match="disk trouble"):
        evaluate.evaluate(["split-lqr"], episodes=2, out=out, config=SHORT, progress=False, quiet=True, overwrite=True)
    assert snapshot(out) == before
    assert sorted(tmp_path.iterdir()) == [out]


def test_replace_folder_keeps_the_old_folder_if_the_new_one_cannot_move(tmp_path, monkeypatch):
    old, new = tmp_path / "run", tmp_path / "new"
    before = fake_run(old)
    new.mkdir()
    (new / "model.zip").write_bytes(b"the new model")
    failing_replace(monkeypatch, lambda src, dst: src == new)
    with pytest.raises(OSError, match="disk trouble"):
        replace_folder(new, old)
    assert snapshot(old) == before and sorted(tmp_path.iterdir()) == [new, old]
    monkeypatch.undo()
    replace_folder(new, old)
    assert snapshot(old) == {"model.zip": b"the new model"} and sorted(tmp_path.iterdir()) == [old]


def test_a_missing_later_policy_is_found_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "results"
    code, err = cli(evaluate.main, evaluate_args(out, "lqr", str(tmp_path / "missing.zip")), capsys)
    assert code == 2 and "missing.zip" in err
    assert not out.exists()


# --- 4. evaluate's errors are messages ---------------------------------------------------------


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "nosuch.zip"], "no model at nosuch.zip"),
        (["--policy", "nosuch"], "unknown policy 'nosuch'"),
        (["--config", '{"nosuch_option": 1}'], "nosuch_option"),
        (["--params", '{"nosuch_param": 1}'], "nosuch_param"),
        (["--episodes", "0"], "argument --episodes: must be >= 1, got 0"),
        (["--num-threads", "0"], "argument --num-threads: must be >= 1, got 0"),
    ],
)
def test_evaluate_errors_are_messages(tmp_path, capsys, args, message):
    argv = ["--episodes", "1", "--out", str(tmp_path / "r"), "--no-progress", *args]
    code, err = cli(evaluate.main, argv, capsys)
    assert code == 2
    assert "error: " in err and message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


# --- 5. memory follows the steps taken ---------------------------------------------------------


def test_a_huge_time_limit_takes_memory_for_the_steps_taken(tmp_path):
    # 10⁸ control steps: preallocated, the episodes' arrays would need hundreds of GiB.
    tracemalloc.start()
    try:
        summary = evaluate.evaluate(
            ["split-lqr"], episodes=2, out=tmp_path / "r", config={"time_limit": 1e6}, progress=False, quiet=True
        )
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20, peak
    assert summary["split-lqr"]["survival_rate"] == 0 and summary["split-lqr"]["mean_length_s"] < 0.2
    # The same motion as under a short limit (the split LQR falls in a few steps; only the
    # observed fraction of the time limit differs).
    long = run_episodes(baseline("split-lqr"), episodes=2, config={"time_limit": 1e6})
    short = run_episodes(baseline("split-lqr"), episodes=2, config={"time_limit": 0.5})
    for a, b in zip(long, short, strict=True):
        assert a.terminated and b.terminated and a.steps == b.steps < 50
        for key in ("states", "actions", "rewards"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


# --- 6. agent folders are code -----------------------------------------------------------------


def test_a_fresh_run_has_a_manifest_and_loads_without_trust(trained, tmp_path):
    files = json.loads((trained / MANIFEST).read_text())["files"]
    on_disk = {p.relative_to(trained).as_posix() for p in trained.rglob("*") if p.is_file()} - {MANIFEST}
    assert set(files) == on_disk and {"model.zip", "model.vecnormalize.pkl", "config.json", "best_model.zip"} <= on_disk
    assert any(name.startswith("ckpt_") for name in files)
    for name, digest in files.items():
        assert hashlib.sha256((trained / name).read_bytes()).hexdigest() == digest
    assert load_agent(trained / "model.zip").name == "run"
    summary = evaluate.evaluate(
        [str(trained / "ckpt_64.zip")], episodes=1, out=None, config=SHORT, progress=False, quiet=True
    )
    assert list(summary) == ["run"]


class Touch:
    """A pickle that creates a file when loaded: what a hostile normaliser could do."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def copy_run(trained: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(trained, tmp_path / "copy"))


def test_a_tampered_pickle_is_refused_before_it_runs(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    marker = tmp_path / "pwned"
    (run / "model.vecnormalize.pkl").write_bytes(pickle.dumps(Touch(marker)))
    with pytest.raises(UntrustedAgentError, match="does not match its sha256") as e:
        load_agent(run / "model.zip")
    assert "--trust" in str(e.value) and "pickles" in str(e.value)
    code, err = cli(evaluate.main, evaluate_args(tmp_path / "r", str(run / "model.zip")), capsys)
    assert code == 2 and "--trust" in err
    assert not marker.exists() and not (tmp_path / "r").exists()


def test_trust_loads_a_changed_or_unlisted_agent(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "name": "edited"}))
    with pytest.raises(UntrustedAgentError, match="config.json does not match"):
        load_agent(run / "model.zip")
    assert load_agent(run / "model.zip", trust=True).name == "edited"
    (run / MANIFEST).unlink()
    code, err = cli(evaluate.main, evaluate_args(tmp_path / "r", str(run / "model.zip")), capsys)
    assert code == 2 and f"no {MANIFEST}" in err and "--trust" in err
    assert evaluate.main([*evaluate_args(tmp_path / "r", str(run / "model.zip")), "--trust"]) == 0
    assert list(json.loads((tmp_path / "r" / "summary.json").read_text())) == ["edited"]


def test_an_added_pickle_is_refused(trained, tmp_path):
    # A checkpoint's normaliser that training never wrote (so it is not in the manifest).
    run = copy_run(trained, tmp_path)
    (run / "ckpt_64.vecnormalize.pkl").unlink()
    with pytest.raises(UntrustedAgentError, match="listed in .* but missing"):
        load_agent(run / "ckpt_64.zip")
    (run / "ckpt_64.vecnormalize.pkl").write_bytes(pickle.dumps(Touch(tmp_path / "pwned")))
    data = json.loads((run / MANIFEST).read_text())
    del data["files"]["ckpt_64.vecnormalize.pkl"]
    (run / MANIFEST).write_text(json.dumps(data))
    with pytest.raises(UntrustedAgentError, match="is not in"):
        load_agent(run / "ckpt_64.zip")
    assert not (tmp_path / "pwned").exists()


def test_figures_has_trust_too(trained, tmp_path, monkeypatch, capsys):
    run = copy_run(trained, tmp_path)
    (run / MANIFEST).unlink()
    drawn = []
    monkeypatch.setattr(figures, "make_figures", lambda policy, *a, **k: drawn.append(policy) or {"figures": []})
    code, err = cli(figures.main, ["--policy", str(run / "model.zip"), "--animation", "none"], capsys)
    assert code == 2 and f"no {MANIFEST}" in err and "--trust" in err and not drawn
    assert figures.main(["--policy", str(run / "model.zip"), "--animation", "none", "--trust"]) == 0
    assert [p.name for p in drawn] == ["run"]


def test_paper_has_trust_too(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    (run / MANIFEST).unlink()
    args = [
        "--out",
        str(tmp_path / "paper"),
        "--time-limit",
        "0.05",
        "--no-figures",
        "--policy",
        str(run / "model.zip"),
    ]
    code, err = cli(paper.main, args, capsys)
    assert code == 2 and f"no {MANIFEST}" in err and not (tmp_path / "paper").exists()
    assert paper.main([*args, "--trust"]) == 0


# --- the main job, twice ---------------------------------------------------------------------


def test_the_main_job_runs_twice_into_the_same_folder(tmp_path, monkeypatch):
    # Figures and the paper's scenario are test_training's concern: stubbed here for speed.
    monkeypatch.setattr(figures, "make_figures", lambda *a, **k: {})
    monkeypatch.setattr(paper, "run_paper", lambda *a, **k: {})
    args = ["--out", str(tmp_path), "--episodes", "1", "--timesteps", "64", "--num-envs", "2", "--num-threads", "1"]
    for _ in range(2):
        assert main.main([*args, "--time-limit", "0.2", "--animation", "none", "--no-progress"]) == 0
        assert len(json.loads((tmp_path / "summary.json").read_text())) == 3
        assert (tmp_path / "agent" / MANIFEST).is_file()
    written = sorted(
        p.name for p in tmp_path.iterdir() if not p.name.startswith(("episodes_", "summary", "evaluation"))
    )
    assert written == ["agent", "main.json"]
