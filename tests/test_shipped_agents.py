"""The shipped agents (``unirider.agents``): each loads, rides its card's test episodes as its
``results.json`` says, sits in the folder layout ``huggingface_sb3`` pushes to a hub, and is
refused when a file does not match its manifest."""

from __future__ import annotations

import json
import pickle
import shlex
import shutil

import pytest

pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

import unirider  # noqa: E402
from unirider import agents  # noqa: E402
from unirider.evaluation import agents as agent_files  # noqa: E402
from unirider.evaluation.agents import UntrustedAgentError, hub_model_name  # noqa: E402
from unirider.evaluation.ceiling import SUCCESS  # noqa: E402
from unirider.evaluation.cli import evaluate_policy, main  # noqa: E402
from unirider.evaluation.metrics import column  # noqa: E402
from unirider.evaluation.outputs import MANIFEST, read_manifest  # noqa: E402
from unirider.evaluation.streams import TEST_SEED  # noqa: E402

from training.package_agent import task_entries  # noqa: E402

#: The README's headline agents, the best PPO agent of each task of the suite but balance, the
#: riders with muscles, and the one policy for every task of the suite.
EXPECTED = [
    "ppo-ride",
    "ppo-ride-residual-lqr",
    "ppo-push",
    "ppo-track",
    "ppo-cruise",
    "ppo-ride-muscle",
    "ppo-cruise-muscle",
    "ppo-suite",
]
#: The agents trained on the suite's mixture: their card covers every task of the suite.
SUITE_AGENTS = ["ppo-suite"]


def test_the_headline_agents_are_shipped():
    assert set(EXPECTED) <= set(agents.list())


def rides():
    """(agent, task) of every shipped agent and each task its card reports."""
    return [(name, task) for name in agents.list() for task in task_entries(agents.results(name))]


@pytest.mark.parametrize(("name", "task"), rides())
def test_a_shipped_agent_rides_its_test_episodes_as_its_card_says(name, task):
    policy = agents.load(name)
    card = agents.results(name)
    entry = task_entries(card)[task]
    check = entry["check"]
    indices = check["episodes"]
    # The leading run of consecutive episodes in one batch, each later one (the falls) alone.
    prefix = next((k for k, i in enumerate(indices) if i != k), len(indices))
    runs = ([(0, prefix)] if prefix else []) + [(i, 1) for i in indices[prefix:]]
    rows = {}
    for first, n in runs:
        _, r = evaluate_policy(policy, task, n, card["seed"], 1, config=entry["config"], progress=False, first=first)
        rows.update(
            {
                first + j: (column(r, "survived")[j], column(r, "length_s")[j], column(r, "return")[j])
                + (column(r, "tracked")[j],)
                for j in range(n)
            }
        )
    for k, i in enumerate(indices):
        survived, length, ret, tracked = rows[i]
        assert bool(survived) == check["survived"][k], f"{name}, test episode {i}"
        if "tracked" in check:  # a task whose success is following the reference (track)
            assert bool(tracked) == check["tracked"][k], f"{name}, test episode {i}"
        assert length == pytest.approx(check["length_s"][k], abs=1e-9), f"{name}, test episode {i}"
        assert ret == pytest.approx(check["return"][k], rel=1e-6), f"{name}, test episode {i}"
    s = entry["summary"]
    # The check episodes include a fall wherever the card's episodes have one (the test would
    # not see one otherwise), and on track a ride that survived off the reference.
    assert not all(check["survived"]) or s["survival_rate"] == 1.0, "no fall among the check episodes"
    if "tracked" in check and s["tracking_rate"] < s["survival_rate"]:
        assert any(ok and not on for ok, on in zip(check["survived"], check["tracked"], strict=True))
    assert s["survival_ci95"][0] <= s["survival_rate"] <= s["survival_ci95"][1]
    assert s["episodes"] >= 100
    assert card["n_eval_episodes"] == sum(e["summary"]["episodes"] for e in task_entries(card).values())


def test_an_agents_episode_is_the_same_alone_and_among_others():
    """Every rider's actions are its own: torch's kernels block a forward pass by its rows, and
    before the fixed blocks of ``policies.FORWARD_ROWS`` every one of these episodes returned
    1e-6 to 2e-5 less alone than among 16 (and the check episodes of a card ridden alone could
    miss it: ppo-suite's track episode 8 by 0.06)."""
    policy = agents.load("ppo-ride")
    _, batch = evaluate_policy(policy, "ride", 16, TEST_SEED, 1, progress=False)
    for i in (0, 3, 15):
        _, alone = evaluate_policy(policy, "ride", 1, TEST_SEED, 1, progress=False, first=i)
        assert column(alone, "return")[0] == column(batch, "return")[i], f"test episode {i}"
        assert column(alone, "length_s")[0] == column(batch, "length_s")[i]


def test_a_suite_agent_reports_every_task_of_the_suite_on_its_held_out_configuration():
    from unirider.evaluation.ceiling import SUITE_TASKS, task_config

    for name in SUITE_AGENTS:
        card = agents.results(name)
        assert card["task"] == "suite"
        entries = task_entries(card)
        assert list(entries) == list(SUITE_TASKS)
        for task, entry in entries.items():
            assert entry["config"] == json.loads(json.dumps(task_config(task))), task
            assert entry["summary"]["episodes"] == entries["balance"]["summary"]["episodes"]


@pytest.mark.parametrize("name", agents.list())
def test_a_shipped_agent_is_a_hub_folder_with_its_model_card(name, tmp_path):
    folder = agents.folder(name)
    cfg = json.loads((folder / "config.json").read_text())
    assert cfg["env_id"] == unirider.ENV_ID
    model = hub_model_name(cfg["algo"], cfg["env_id"])
    assert model == f"{cfg['algo']}-unirider-IwaseAstrom-v{unirider.env.LATEST_VERSION}.zip"
    files = {p.name for p in folder.iterdir()}
    assert files == {model, "vec_normalize.pkl", "config.json", "results.json", "README.md", MANIFEST}
    assert set(read_manifest(folder)) == files - {MANIFEST}
    # Loadable the way huggingface_sb3's users load a downloaded file.
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    # 20 observations, and the six muscle activations on a body with muscles.
    effective = cfg["env_effective_config"]  # a mixture's is one configuration per task
    configs = [effective] if "actuator" in effective else list(effective.values())
    muscles = any(c["actuator"] == "muscle" for c in configs)
    assert PPO.load(folder / model, device="cpu").observation_space.shape == ((26,) if muscles else (20,))
    with open(folder / "vec_normalize.pkl", "rb") as f:
        assert isinstance(pickle.load(f), VecNormalize)
    # The model card: Hugging Face's YAML front matter, the command, the results with intervals.
    text = (folder / "README.md").read_text()
    assert text.startswith("---\n")
    meta = yaml.safe_load(text.split("---\n")[1])
    assert meta["library_name"] == "stable-baselines3"
    assert unirider.ENV_ID in meta["tags"]
    results = meta["model-index"][0]["results"]
    assert all(r["dataset"]["type"] == unirider.ENV_ID for r in results)
    card = agents.results(name)
    entries = task_entries(card)
    assert cfg["command"] in text and cfg["command"].startswith("python -m training.train --algo")
    assert f"--task {cfg['task']}" in cfg["command"] and card["task"] == cfg["task"]
    if card["task"] == "suite":  # one result per task: its success as the suite counts it
        assert [r["dataset"]["name"] for r in results] == [
            f"{unirider.ENV_ID} (task {t}, held-out bodies)" for t in entries
        ]
        assert all({m["type"] for m in r["metrics"]} == {"success_rate"} for r in results)
    else:
        (result,) = results
        assert {m["type"] for m in result["metrics"]} == {"mean_reward", "survival_rate"} | (
            {"tracking_rate"} if card["task"] in SUCCESS else set()
        )
    for task, entry in entries.items():
        s = entry["summary"]
        tracked = task in SUCCESS
        rates = [("survival_rate", "survival_ci95")] + ([("tracking_rate", "tracking_rate_ci95")] if tracked else [])
        for key, ci in rates:
            assert f"{100 * s[key]:.1f} % [{100 * s[ci][0]:.1f}, {100 * s[ci][1]:.1f}]" in text, (task, key)
    # The command the card gives for its figures runs, and evaluates the agent on its own task,
    # configuration and episodes (here on two of them; a suite agent's first task, balance).
    lines = [line for line in text.splitlines() if line.startswith("Reproduce")]
    assert len(lines) == len(entries)
    task, entry = next(iter(entries.items()))
    reproduce = shlex.split(lines[0].split("`")[1])
    assert reproduce[:3] == ["python", "-m", "unirider.evaluation"]
    args = reproduce[3:]
    assert args[args.index("--episodes") + 1] == str(entry["summary"]["episodes"])
    args[args.index("--episodes") + 1] = "2"
    assert main([*args, "--out", str(tmp_path / "eval"), "--no-progress"]) == 0
    assert json.loads((tmp_path / "eval" / "summary.json").read_text())[name]["source"] == f"agent:{name}"
    meta = json.loads((tmp_path / "eval" / "evaluation.json").read_text())
    assert (meta["task"], meta["seed"], meta["first_episode"]) == (task, card["seed"], card["first_episode"])
    assert meta["config"] == entry["config"]


@pytest.mark.parametrize("name", agents.list())
def test_the_cards_command_trains_the_agents_settings(name):
    from dataclasses import asdict

    from training.train import TrainConfig, parse_args

    cfg = json.loads((agents.folder(name) / "config.json").read_text())
    given = asdict(parse_args(shlex.split(cfg["command"])[3:]).resolved())
    trained = {**asdict(TrainConfig()), **cfg}  # a run older than a field trained with its default
    differ = {k: (v, trained[k]) for k, v in given.items() if k not in ("out", "progress_bar", "verbose")}
    assert {k: d for k, d in differ.items() if d[0] != (tuple(d[1]) if isinstance(d[1], list) else d[1])} == {}


def test_an_agent_rides_the_body_it_was_trained_on_and_refuses_another(tmp_path, capsys):
    muscle, direct = agents.load("ppo-ride-muscle"), agents.load("ppo-ride")
    assert (muscle.config, direct.config) == ({"actuator": "muscle"}, {"actuator": "direct"})
    out = tmp_path / "eval"
    argv = ["--policy", "agent:ppo-ride-muscle", "--policy", "agent:ppo-ride", "--policy", "muscle_lqr"]
    assert main([*argv, "--episodes", "1", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [summary[n]["own_config"]["actuator"] for n in ("ppo-ride-muscle", "ppo-ride", "muscle_lqr")] == [
        "muscle", "direct", "muscle",
    ]  # fmt: skip
    for policy, config in ((muscle, {"actuator": "direct"}), (direct, {"actuator": "muscle"})):
        with pytest.raises(ValueError, match=f"{policy.name} rides with actuator"):
            evaluate_policy(policy, "ride", 1, progress=False, config=config)
    bad = ["--policy", "agent:ppo-ride-muscle", "--config", '{"actuator": "direct"}', "--episodes", "1"]
    assert main([*bad, "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert 'ppo-ride-muscle rides with actuator = "muscle"' in capsys.readouterr().err
    assert not (tmp_path / "x" / "summary.json").exists()


@pytest.fixture
def shipped_copy(tmp_path, monkeypatch):
    """A copy of the shipped agents that a test may alter."""
    root = tmp_path / "agents"
    shutil.copytree(agent_files.SHIPPED, root, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    monkeypatch.setattr(agent_files, "SHIPPED", root)
    return root


def test_a_changed_or_added_file_is_refused_and_trust_overrides(shipped_copy):
    folder = shipped_copy / "ppo-ride"
    with open(folder / "vec_normalize.pkl", "ab") as f:
        f.write(b"\0")
    with pytest.raises(UntrustedAgentError, match="vec_normalize.pkl does not match its sha256"):
        agents.load("ppo-ride")
    agents.load("ppo-ride", trust=True)  # the pickle still loads: the trailing byte is never read
    (shipped_copy / "ppo-ride-residual-lqr" / "extra.pkl").write_bytes(b"")
    with pytest.raises(UntrustedAgentError, match="extra.pkl is not in"):
        agents.load("ppo-ride-residual-lqr")


def test_an_unknown_agent_names_the_shipped_ones():
    with pytest.raises(
        ValueError, match="no shipped agent 'ppo-nope': use one of ppo-cruise, ppo-cruise-muscle, ppo-push, ppo-ride,"
    ):
        agents.load("ppo-nope")


def test_the_evaluation_takes_agent_names(tmp_path, capsys):
    out = tmp_path / "eval"
    assert (
        main(
            [
                "--policy",
                "agent:ppo-ride-residual-lqr",
                "--policy",
                "lqr",
                "--episodes",
                "2",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ppo-ride-residual-lqr"]["source"] == "agent:ppo-ride-residual-lqr"
    assert summary["ppo-ride-residual-lqr"]["trained"]["residual"] == "lqr"
    assert main(["--policy", "agent:nope", "--episodes", "1", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "no shipped agent 'nope'" in capsys.readouterr().err


def test_a_run_of_an_unknown_algorithm_is_refused_by_name(tmp_path):
    (tmp_path / "model.zip").write_bytes(b"")
    (tmp_path / "config.json").write_text('{"algo": "dqn"}')
    with pytest.raises(ValueError, match=r"unknown algo 'dqn' in .*config\.json \(use ppo or sac\)"):
        agent_files.load_agent(tmp_path / "model.zip", trust=True)
