"""One vocabulary for the controllers: the core's names (``unirider._core.CONTROLLERS``) on
every command line, the older ones (``CONTROLLER_ALIASES``: ``lqr``, ``split-lqr``,
``orbit-lqr``) accepted wherever a policy or controller is named, resolved in
``unirider.evaluation.policies`` only. A policy given by an older name keeps it as its label
(its rows, its ``episodes_<name>.csv``); what compares names finds it by either."""

from __future__ import annotations

import argparse
import json
import re

import pytest
import unirider
from unirider._core import CONTROLLER_ALIASES, CONTROLLERS
from unirider.evaluation import agents, compare, datasets, suite
from unirider.evaluation.__main__ import main as evaluation_main
from unirider.evaluation.policies import (
    BASELINES,
    RESIDUALS,
    baseline,
    canonical,
    find_name,
    is_baseline,
    residual_controller,
    same_baseline,
    spellings,
)

from training import curves, zoo

SHORT = {"time_limit": 0.3}
OLD_NAMES = tuple(CONTROLLER_ALIASES)


def test_the_baselines_and_residuals_are_the_cores_controllers():
    assert list(BASELINES) == [*CONTROLLERS, "zero"]
    assert all(BASELINES[c] == c for c in CONTROLLERS) and BASELINES["zero"] is None
    assert list(RESIDUALS) == ["none", *(c for c in CONTROLLERS if c != "mpc")]
    assert OLD_NAMES and all(canonical(a) in CONTROLLERS for a in OLD_NAMES)


def test_every_older_name_resolves_to_the_cores_name():
    for old, own in CONTROLLER_ALIASES.items():
        assert canonical(old) == own and is_baseline(old) and same_baseline(old, own)
        assert baseline(old).controller == own and baseline(old).name == old  # it keeps its name
        assert spellings(old)[0] == own and old in spellings(own)
    assert canonical("agent:ppo-ride") == "agent:ppo-ride" and not is_baseline("runs/x.zip")
    assert residual_controller("lqr") == residual_controller("trim_lqr") == "trim_lqr"
    assert residual_controller("none") is None
    with pytest.raises(ValueError, match="unknown residual 'mpc'"):
        residual_controller("mpc")
    with pytest.raises(ValueError, match="use one of trim_lqr, split_lqr, mpc, orbit_lqr, muscle_lqr, zero"):
        baseline("LQR")


def test_a_name_finds_its_label_by_either_spelling():
    assert find_name("trim_lqr", ["lqr", "mpc"]) == "lqr"
    assert find_name("lqr", ["trim_lqr", "mpc"]) == "trim_lqr"
    assert find_name("lqr", ["lqr", "trim_lqr"]) == "lqr"  # the exact label first
    assert find_name("orbit_lqr", ["lqr", "mpc"]) is None
    assert find_name("agent:x", ["agent:x"]) == "agent:x" and find_name("agent:y", ["agent:x"]) is None


def _evaluate(tmp_path, name, *args):
    out = tmp_path / name
    argv = [*args, "--episodes", "2", "--config", json.dumps(SHORT), "--out", str(out), "--no-progress"]
    assert evaluation_main(argv) == 0
    return out


def test_an_older_name_keeps_its_label_and_files_and_against_finds_it_by_the_new(tmp_path, capsys):
    out = _evaluate(tmp_path, "old", "--policy", "lqr", "--policy", "split_lqr", "--against", "trim_lqr")
    assert list(json.loads((out / "summary.json").read_text())) == ["lqr", "split_lqr"]
    assert (out / "episodes_lqr.csv").is_file() and (out / "episodes_split_lqr.csv").is_file()
    comparison = json.loads((out / "comparison.json").read_text())
    assert comparison["reference"] == "lqr" and [p["policy"] for p in comparison["pairs"]] == ["split_lqr"]
    new = _evaluate(tmp_path, "new", "--policy", "trim_lqr", "--policy", "split-lqr", "--against", "lqr")
    assert json.loads((new / "comparison.json").read_text())["reference"] == "trim_lqr"
    # The same episodes under either name: the same rows but for the policy's name.
    old_rows = (out / "episodes_lqr.csv").read_text().replace(",lqr,", ",trim_lqr,")
    assert old_rows == (new / "episodes_trim_lqr.csv").read_text()
    # compare pairs an older folder against the new name (its default), and the other way round.
    assert compare.main([str(out), "--out", str(tmp_path / "c1"), "--quiet"]) == 0
    assert json.loads((tmp_path / "c1" / "comparison.json").read_text())["reference"] == "lqr"
    assert compare.main([str(new), "--against", "lqr", "--out", str(tmp_path / "c2"), "--quiet"]) == 0
    assert json.loads((tmp_path / "c2" / "comparison.json").read_text())["reference"] == "trim_lqr"
    capsys.readouterr()


def test_the_suites_floor_and_references_are_found_by_either_name(tmp_path):
    result = suite.suite(["lqr", "zero"], episodes=1, references=["zero", "trim_lqr"], curve_episodes=1,
                         impulses=[0.0], tasks=("balance",), bodies=None, quiet=True)  # fmt: skip
    assert list(result["summary"]) == ["lqr", "zero"], "the default floor trim_lqr is the policy lqr: not added again"
    assert result["ceiling"]["balance"]["references"] == ["zero", "lqr"]


def test_training_recipes_take_either_name_for_the_residual():
    from training.train import TrainConfig, parse_args

    old, new = parse_args(["--residual", "lqr"]), parse_args(["--residual", "trim_lqr"])
    assert old.action_scale == new.action_scale == zoo.load("ppo", "ride", "trim_lqr")["action_scale"]
    assert zoo.load("ppo", "ride", "lqr") == zoo.load("ppo", "ride", "trim_lqr") != zoo.load("ppo", "ride")
    # The run's folder is named as the residual was given (an older script finds its runs).
    assert TrainConfig(residual="lqr").resolved().out == "runs/ppo-ride-residual-lqr-s0"
    assert TrainConfig(residual="trim_lqr").resolved().out == "runs/ppo-ride-residual-trim_lqr-s0"
    assert "unknown residual 'mpc' (use none, trim_lqr, split_lqr, orbit_lqr, muscle_lqr)" in str(
        TrainConfig(residual="mpc").problems()
    )
    with pytest.raises(SystemExit):
        parse_args(["--residual", "mpc"])


def test_an_agent_trained_on_an_unknown_residual_is_refused_not_ridden_alone():
    assert agents.trained_residual({"residual": "lqr"}, "config.json") == "trim_lqr"
    assert agents.trained_residual({}, "config.json") is None
    with pytest.raises(agents.AgentLoadError, match="config.json: unknown residual 'lqr2'"):
        agents.trained_residual({"residual": "lqr2"}, "config.json")


def test_learning_curves_take_either_name_for_a_baseline():
    parse = curves.name_type(CONTROLLERS, "baseline")
    assert parse("lqr") == "lqr" and parse("trim_lqr") == "trim_lqr"
    with pytest.raises(argparse.ArgumentTypeError, match="unknown baseline 'zero'"):
        parse("zero")
    assert curves.label("lqr") == curves.label("trim_lqr") == "trim LQR"


def test_the_suites_tasks_are_the_cores():
    assert set(suite.SUITE_TASKS) <= set(unirider.TASKS)


def test_datasets_read_the_cores_tasks_and_controllers():
    assert set(datasets.CONTROLLER_CLASSES) == set(CONTROLLERS)
    task = next(a for a in datasets.parser()._actions if a.dest == "task")
    assert tuple(task.choices) == unirider.TASKS
    assert datasets.default_id("ride", "lqr") == datasets.default_id("ride", "trim_lqr") == "unirider/ride/medium-v0"
    # A controller keeps its start's reference speed: a task whose reference changes is refused.
    actor = datasets.dataset_actor("trim_lqr")
    with pytest.raises(ValueError, match="speed_profile 'both' changes it"):
        datasets.check_actor(actor, {"speed_profile": "both"})
    datasets.check_actor(datasets.random_actor(), {"speed_profile": "both"})


def _parsers() -> dict[str, argparse.ArgumentParser]:
    from unirider.evaluation import bodies, cli, figures, push_curve, train_rllib
    from unirider.viewer import live

    from training import train

    def parser_of(main) -> argparse.ArgumentParser:
        """The parser a ``main`` builds, caught at ``parse_args``."""
        caught = {}

        class Caught(Exception):
            pass

        def grab(self, *a, **k):
            caught["p"] = self
            raise Caught

        original = argparse.ArgumentParser.parse_args
        argparse.ArgumentParser.parse_args = grab
        try:
            main(["--help"])
        except Caught:
            pass
        finally:
            argparse.ArgumentParser.parse_args = original
        return caught["p"]

    return {
        "evaluation": cli.parser(),
        "suite": suite.parser(),
        "push-curve": push_curve.parser(),
        "dataset": datasets.parser(),
        "bodies": parser_of(bodies.main),
        "figures": parser_of(figures.main),
        "compare": parser_of(compare.main),
        "train": parser_of(train.parse_args),
        "rllib": parser_of(train_rllib.main),
        "curves": parser_of(curves.main),
        "live": parser_of(live.main),
    }


def _help(parser: argparse.ArgumentParser) -> str:
    """The parser's help and its subcommands' (``bodies grid``)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return parser.format_help() + "".join(_help(p) for a in subs for p in a.choices.values())


OLD_WORD = re.compile(r"(?<![\w/.-])(" + "|".join(map(re.escape, OLD_NAMES)) + r")(?![\w-])")


@pytest.mark.parametrize("name", list(_parsers()))
def test_the_help_names_the_controllers_by_the_cores_names(name):
    text = _help(_parsers()[name])
    assert not OLD_WORD.findall(text), f"{name} --help names older controller names: {OLD_WORD.findall(text)}"
