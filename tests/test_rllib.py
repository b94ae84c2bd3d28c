"""Ray RLlib: the registered creator in RLlib's own env runners (both vectorize modes), two PPO
iterations with an env runner on each of two Ray nodes (the session's ``ray_cluster``) through
docs/cluster.md's command, both nodes sampling, and the trained policy under the same evaluation
as every other policy."""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("ray.rllib")  # the test extra installs ray[rllib]

from unirider import IwaseAstromEnv, IwaseAstromVectorEnv, rllib  # noqa: E402
from unirider.evaluation import train_rllib  # noqa: E402
from unirider.evaluation.agents import UntrustedAgentError, load_policy  # noqa: E402
from unirider.evaluation.cli import evaluate  # noqa: E402
from unirider.evaluation.outputs import MANIFEST  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"time_limit": 0.3}
#: Sizes that make the README's command a test: small batches, one epoch.
TEST_SIZES = [
    "--train-batch-size",
    "256",
    "--minibatch-size",
    "128",
    "--num-epochs",
    "1",
    "--task",
    "balance",
    "--checkpoint-every",
    "1",
]


def test_the_creator_passes_env_config_through():
    env = rllib.make_env({"task": "balance", "config": {"time_limit": 2.0}, "params": {"m_b": 25.0}, "num_threads": 1})
    assert isinstance(env, IwaseAstromEnv) and env.task == "balance"
    assert env.batch.config["time_limit"] == 2.0 and env.batch.model.params["m_b"] == 25.0
    venv = rllib.make_env({"task": "ride", "num_envs": 5, "num_threads": 1, "controller": "trim_lqr"})
    assert (
        isinstance(venv, IwaseAstromVectorEnv) and venv.num_envs == 5 and venv.batch.config["controller"] == "trim_lqr"
    )
    scaled = rllib.make_env({"task": "balance", "num_envs": 2, "action_scale": 0.5})
    plain = rllib.make_env({"task": "balance", "num_envs": 2})
    assert scaled.single_action_space == plain.single_action_space
    np.testing.assert_array_equal(scaled.reset(seed=3)[0], plain.reset(seed=3)[0])
    action = np.array([[1.0, -0.4, 3.0], [0.2, 0.0, -1.0]], np.float32)
    # The agent's action is clipped to the box, then scaled: as unirider.env.scale_actions.
    np.testing.assert_array_equal(scaled.step(action)[0], plain.step(0.5 * np.clip(action, -1, 1))[0])
    quiet = rllib.make_env({"task": "balance", "num_envs": 2, "infos": False})
    assert quiet.reset(seed=0)[1] == {} and quiet.step(np.zeros((2, 3), np.float32))[4] == {}
    assert rllib.make_env({"task": "balance", "infos": False}).reset(seed=0)[1] == {}
    assert "cp" in plain.step(np.zeros((2, 3), np.float32))[4]
    with pytest.raises(ValueError, match=r"unknown env_config key\(s\) \['num_env'\]"):
        rllib.make_env({"num_env": 4})
    with pytest.raises(ValueError, match="action_scale"):
        rllib.make_env({"action_scale": float("nan")})
    with pytest.raises(ValueError, match="unknown"):
        rllib.make_env({"config": {"no_such_option": 1.0}})


def test_register_puts_the_creator_into_tunes_registry():
    from ray.tune.registry import ENV_CREATOR, _global_registry

    assert rllib.register() == "unirider"
    creator = _global_registry.get(ENV_CREATOR, "unirider")
    assert isinstance(creator({"num_envs": 3, "task": "balance"}), IwaseAstromVectorEnv)
    with pytest.raises(ValueError, match="name"):
        rllib.register("")


@pytest.mark.filterwarnings("ignore:.*Overriding environment rllib-single-agent-env-v0")  # RLlib's, per runner
@pytest.mark.parametrize(
    "mode, form",
    [(gym.VectorizeMode.VECTOR_ENTRY_POINT, IwaseAstromVectorEnv), (gym.VectorizeMode.SYNC, gym.vector.SyncVectorEnv)],
)
def test_rllibs_env_runner_builds_and_samples_the_registered_env(mode, form):
    """RLlib's own env runner, in this process: the native VectorEnv for the vector entry
    point, a SyncVectorEnv of single Envs otherwise."""
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    cfg = train_rllib.RLlibConfig(num_env_runners=1, envs_per_runner=3, task="balance", env_config=SHORT).resolved()
    config = train_rllib.ppo_config(cfg, rllib.register()).env_runners(num_env_runners=0, gym_env_vectorize_mode=mode)
    runner = SingleAgentEnvRunner(config=config)
    try:
        env = runner.env.unwrapped
        assert isinstance(env, form) and env.num_envs == 3
        if form is gym.vector.SyncVectorEnv:
            assert all(isinstance(e.unwrapped, IwaseAstromEnv) for e in env.envs)
        episodes = runner.sample(num_timesteps=60, random_actions=True)
        assert sum(len(e) for e in episodes) >= 60
    finally:
        runner.stop()


def test_settings_out_of_range_are_refused():
    with pytest.raises(ValueError, match="num_env_runners must be >= 1"):
        train_rllib.RLlibConfig(num_env_runners=0).resolved()
    with pytest.raises(ValueError, match="minibatch_size must be <= train_batch_size"):
        train_rllib.RLlibConfig(train_batch_size=100, minibatch_size=200).resolved()
    with pytest.raises(ValueError, match="residual"):
        train_rllib.RLlibConfig(residual="pid").resolved()
    assert train_rllib.RLlibConfig(residual="lqr").resolved().action_scale == 0.1


def readme_command() -> list[str]:
    """docs/cluster.md's ``unirider-rllib --address auto …`` line, as the module it runs."""
    text = (ROOT / "docs" / "cluster.md").read_text(encoding="utf-8")
    lines = [line.split("#", 1)[0].strip() for line in text.splitlines()]
    found = [line for line in lines if line.startswith("unirider-rllib") and "--address auto" in line]
    assert len(found) == 1, f"docs/cluster.md: want one 'unirider-rllib --address auto …' line, got {found}"
    assert any(re.match(r"ray start --head\b", line) for line in lines) and any(
        re.match(r"ray start --address\b", line) for line in lines
    )
    return ["python", "-m", "unirider.evaluation.train_rllib", *shlex.split(found[0])[1:]]


@pytest.fixture(scope="module")
def cluster(ray_cluster):
    """The session's Ray cluster: two nodes of one CPU each on this machine (tests/conftest.py)."""
    return ray_cluster


@pytest.fixture(scope="module")
def trained(cluster, tmp_path_factory) -> Path:
    """docs/cluster.md's command, run as its own driver against the two nodes' address."""
    argv = readme_command()
    assert argv[:3] == ["python", "-m", "unirider.evaluation.train_rllib"]
    assert argv[argv.index("--num-env-runners") + 1] == "2" and argv[argv.index("--iterations") + 1] == "2"
    argv[argv.index("--address") + 1] = cluster.address
    out = tmp_path_factory.mktemp("rllib") / "run"
    r = subprocess.run(
        [sys.executable, *argv[1:], *TEST_SIZES, "--out", str(out)], capture_output=True, text=True, timeout=400
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"saved {out}/checkpoint: 2 iterations" in r.stdout
    return out


def test_two_ppo_iterations_with_an_env_runner_on_each_of_two_nodes(cluster, trained):
    results = json.loads((trained / "results.json").read_text())["iterations"]
    assert [r["iteration"] for r in results] == [1, 2]
    assert all(r["env_steps_sampled"] >= 256 and r["healthy_env_runners"] == 2 for r in results)
    assert all(np.isfinite(r["episode_return_mean"]) and r["episode_len_mean"] >= 1 for r in results)
    # Both nodes' runners sampled in every iteration, and their steps are the iteration's.
    for r in results:
        assert set(r["env_steps_by_node"]) == cluster.node_ids and min(r["env_steps_by_node"].values()) > 0, r
        assert sum(r["env_steps_by_node"].values()) == r["env_steps_sampled"]
    config = json.loads((trained / "config.json").read_text())
    assert config["framework"] == "rllib" and config["num_env_runners"] == 2 and config["envs_per_runner"] == 8
    assert config["cluster"]["cpus"] == 2 and config["cluster"]["nodes"] == 2
    assert [r["index"] for r in config["cluster"]["env_runners"]] == [1, 2]
    assert {r["node"] for r in config["cluster"]["env_runners"]} == cluster.node_ids
    assert config["env_effective_config"]["time_limit"] > 0
    assert (trained / "checkpoint" / "rllib_checkpoint.json").is_file()
    assert (trained / "checkpoints" / "iteration_0001" / "rllib_checkpoint.json").is_file()
    listed = set(json.loads((trained / MANIFEST).read_text())["files"])
    files = {p.relative_to(trained).as_posix() for p in trained.rglob("*") if p.is_file()} - {MANIFEST}
    assert listed == files
    assert not [p for p in trained.parent.iterdir() if p.name != "run"], "no staging folder is left beside the run"


def test_the_trained_policy_is_evaluated_like_every_other(trained, tmp_path):
    summary = evaluate(
        ["lqr", str(trained)],
        episodes=3,
        out=tmp_path / "eval",
        config=SHORT,
        progress=False,
        quiet=True,
        against="lqr",
    )
    assert set(summary) == {"lqr", "run"} and summary["run"]["episodes"] == 3
    assert (tmp_path / "eval" / "episodes_run.csv").is_file() and (tmp_path / "eval" / "comparison.json").is_file()
    policy = load_policy(str(trained))
    obs = IwaseAstromVectorEnv(4, task="balance").reset(seed=1)[0]
    a, b = policy.act(obs), policy.act(obs)
    assert a.shape == (4, 3) and np.array_equal(a, b) and np.all(np.abs(a) <= 1.0)
    earlier = load_policy(str(trained / "checkpoints" / "iteration_0001"))
    assert earlier.act(obs).shape == (4, 3)


def test_an_earlier_run_is_kept_and_a_changed_one_refused(trained, tmp_path, capsys):
    before = (trained / "results.json").read_text()
    argv = ["--iterations", "1", "--num-env-runners", "2", "--out", str(trained)]
    assert train_rllib.main(argv) == 2  # refused before any cluster is touched
    assert "--overwrite" in capsys.readouterr().err and (trained / "results.json").read_text() == before
    copy = tmp_path / "copy"
    shutil.copytree(trained, copy)
    state = next((copy / "checkpoint").rglob("module_state.pkl"))
    state.write_bytes(state.read_bytes() + b"\0")
    with pytest.raises(UntrustedAgentError, match="does not match its sha256"):
        load_policy(str(copy))
    (copy / "checkpoint" / "extra.pkl").write_bytes(b"")
    with pytest.raises(UntrustedAgentError, match="is not in"):
        load_policy(str(copy / "checkpoint"), trust=False)
    with pytest.raises(ValueError, match="no RLlib run"):
        load_policy(str(tmp_path))
