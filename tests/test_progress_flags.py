"""Every evaluation command takes the same ``--progress``/``--no-progress`` pair, on by default."""

from __future__ import annotations

import pytest
from unirider.evaluation import bodies, cli, datasets, push_curve, suite


class Stop(Exception):
    """Raised by the stand-in of each command's work: parsing is all these tests run."""


def _caught(monkeypatch, module, name: str):
    seen = {}

    def fake(*args, **kwargs):
        seen["progress"] = kwargs["progress"] if "progress" in kwargs else args[-1]
        raise Stop

    monkeypatch.setattr(module, name, fake)
    return seen


# (main, module whose function does the work, its name, the arguments a run needs)
COMMANDS = {
    "evaluation": (cli.main, cli, "evaluate", ["--policy", "lqr"]),
    "dataset": (datasets.main, datasets, "write_dataset", ["--policy", "lqr", "--out", "unused"]),
    "push-curve": (push_curve.main, push_curve, "push_curve", ["--policy", "lqr"]),
    "suite": (suite.main, suite, "suite", ["--policy", "lqr"]),
    "bodies grid": (bodies.main, bodies, "evaluate_grid", ["grid", "--policy", "lqr"]),
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize(("flags", "expected"), [([], True), (["--progress"], True), (["--no-progress"], False)])
def test_every_evaluation_command_takes_the_progress_pair_on_by_default(
    command, flags, expected, monkeypatch, tmp_path
):
    main, module, name, argv = COMMANDS[command]
    seen = _caught(monkeypatch, module, name)
    if command == "bodies grid":
        argv = [*argv, "--out", str(tmp_path / "grid")]
    with pytest.raises(Stop):
        main([*argv, *flags])
    assert seen["progress"] is expected
