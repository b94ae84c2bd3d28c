"""The shipped hyperparameters (RL Zoo format) as training.train's defaults, SB3's bare
defaults, and the learning-curve figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from training import curves, zoo
from training.train import TrainConfig, build_model, make_vec_env, parse_args, wrap


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_every_shipped_entry_reads_into_a_valid_config(algo: str) -> None:
    import yaml

    entries = yaml.safe_load((zoo.FOLDER / f"{algo}.yml").read_text())
    assert {"ride", "ride-residual-trim_lqr"} <= set(entries)
    for name in entries:
        task, actuator, residual = zoo.entry_parts(name)
        assert zoo.entry_name(task, residual, actuator) == name
        fields = zoo.load(algo, task, residual, actuator=actuator)
        cfg = TrainConfig(algo=algo, task=task, residual=residual, **fields)
        assert cfg.problems() == [], (name, cfg.problems())
        assert cfg.timesteps == int(float(entries[name]["n_timesteps"]))
        assert cfg.actuator == actuator, name


def test_riding_with_muscles_is_asked_for_by_its_actuator_and_trains_its_own_entry(tmp_path: Path) -> None:
    muscle = parse_args(["--task", "ride", "--actuator", "muscle"])
    assert muscle.env_config == {"actuator": "muscle"}
    assert muscle.timesteps == zoo.load("ppo", "ride", actuator="muscle")["timesteps"] > parse_args([]).timesteps
    assert muscle.resolved().out == "runs/ppo-ride-muscle-s0"
    # An --env-config that asks for muscles gets the same recipe; its other keys are added to it.
    same = parse_args(["--env-config", '{"actuator": "muscle", "time_limit": 5}'])
    assert same.env_config == {"actuator": "muscle", "time_limit": 5}
    assert (same.timesteps, same.num_envs, same.lr_schedule) == (muscle.timesteps, muscle.num_envs, "linear")
    assert parse_args(["--task", "cruise", "--actuator", "muscle"]).env_config == {"actuator": "muscle"}
    # A task without a muscle entry trains its own entry on muscles.
    balance = parse_args(["--task", "balance", "--actuator", "muscle"])
    assert balance.env_config == {"actuator": "muscle"}
    assert balance.timesteps == parse_args(["--task", "balance"]).timesteps
    assert parse_args(["--actuator", "direct"]).env_config == {}
    with pytest.raises(SystemExit):  # the two disagree
        parse_args(["--actuator", "direct", "--env-config", '{"actuator": "muscle"}'])
    (tmp_path / "ppo.yml").write_text("ride-muscle:\n  n_envs: 4\n  env_kwargs:\n    actuator: direct\n")
    with pytest.raises(ValueError, match="env_kwargs set actuator 'direct', the name says 'muscle'"):
        zoo.load("ppo", "ride", folder=tmp_path, actuator="muscle")
    with pytest.raises(ValueError, match="unknown actuator 'bone'"):
        zoo.load("ppo", "ride", actuator="bone")


def test_train_takes_the_shipped_defaults_and_a_flag_overrides_them() -> None:
    shipped = zoo.load("ppo", "ride")
    cfg = parse_args(["--algo", "ppo"])
    assert (cfg.timesteps, cfg.num_envs, cfg.log_std_init, cfg.n_steps) == (
        shipped["timesteps"], shipped["num_envs"], shipped["log_std_init"], shipped["n_steps"],
    )  # fmt: skip
    assert parse_args(["--algo", "ppo", "--timesteps", "1234", "--log-std-init", "-2"]).timesteps == 1234
    assert parse_args(["--algo", "ppo", "--log-std-init", "-2"]).log_std_init == -2.0
    residual = parse_args(["--algo", "ppo", "--residual", "lqr"])
    assert residual.action_scale == zoo.load("ppo", "ride", "lqr")["action_scale"]
    sac = parse_args(["--algo", "sac"])
    assert (sac.sac_batch_size, sac.activation, sac.sac_ent_coef) == (256, "relu", "auto")
    assert parse_args(["--algo", "ppo", "--no-normalize"]).normalize is False


def test_unknown_or_unsafe_hyperparameters_are_refused(tmp_path: Path) -> None:
    (tmp_path / "ppo.yml").write_text("ride:\n  n_envs: 4\n  n_stepz: 8\n")
    with pytest.raises(ValueError, match="n_stepz"):
        zoo.load("ppo", "ride", folder=tmp_path)
    (tmp_path / "ppo.yml").write_text("ride:\n  policy_kwargs: \"dict(log_std_init=__import__('os').getpid())\"\n")
    with pytest.raises(ValueError, match="cannot read"):
        zoo.load("ppo", "ride", folder=tmp_path)
    (tmp_path / "ppo.yml").write_text("ride:\n  policy: 'CnnPolicy'\n")
    with pytest.raises(ValueError, match="MlpPolicy"):
        zoo.load("ppo", "ride", folder=tmp_path)
    assert zoo.load("ppo", "paper", folder=tmp_path) == {}


def test_bare_is_sb3s_own_ppo_defaults() -> None:
    cfg = parse_args(["--bare", "--num-envs", "2"]).resolved()
    venv = wrap(make_vec_env(cfg), cfg)
    try:
        model = build_model(cfg, venv, None)
        assert (model.n_steps, model.batch_size, model.n_epochs) == (2048, 64, 10)
        assert float(model.policy.log_std.detach().mean()) == 0.0
        assert model.get_vec_normalize_env() is None
    finally:
        venv.close()


def _fake_run(folder: Path, seed: int, survival: list[float]) -> Path:
    run = folder / f"ppo-ride-s{seed}"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"task": "ride", "eval_episodes": 2, "env_config": {}}))
    rows = [{"timesteps": 1000 * (k + 1), "wall_s": 10.0 * (k + 1) + seed, "survival_rate": s, "mean_return": 100 * s}
            for k, s in enumerate(survival)]  # fmt: skip
    (run / "evaluations.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return run


def test_curves_band_over_seeds_and_write_the_figure_once(tmp_path: Path) -> None:
    a = _fake_run(tmp_path, 0, [0.0, 0.5, 1.0])
    b = _fake_run(tmp_path, 1, [0.0, 0.25, 0.5])
    runs = [curves.read_run(a), curves.read_run(b)]
    assert {r.group for r in runs} == {"ppo-ride"}
    grid, mean, lo, hi = curves.band(runs, "steps", "survival", points=3)
    assert list(grid) == [1000, 2000, 3000] and list(mean) == [0.0, 0.375, 0.75]
    assert list(lo) == [0.0, 0.25, 0.5] and list(hi) == [0.0, 0.5, 1.0]
    out = tmp_path / "curves.png"
    assert curves.main([str(a), str(b), "--out", str(out), "--baselines", "lqr"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = out.stat().st_mtime_ns
    assert curves.main([str(a), "--out", str(out), "--baselines"]) == 2  # kept without --overwrite
    assert out.stat().st_mtime_ns == before
    assert curves.main([str(tmp_path / "nothing"), "--out", str(tmp_path / "x.png")]) == 2
    assert not (tmp_path / "x.png").exists()
