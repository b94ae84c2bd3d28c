"""Reliability of the newest surfaces (issue 29): a shipped agent finds its normaliser however
it is named, two runs on one ``--out`` cannot both succeed, the console script has every
subcommand, every argument is refused before any work with a message naming it, output
folders keep the umask, and the core's errors name the option and its bound."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import os
import re
import shutil
import stat
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import unirider
from unirider import _core
from unirider.env import make_batch
from unirider.evaluation import bodies, ceiling, cli, compare, figures, push_curve, suite
from unirider.evaluation.outputs import MANIFEST, OutInUseError, claim_out, lock_path, locked, staged_run, write_files

ROOT = Path(__file__).resolve().parents[1]
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None
needs_sb3 = pytest.mark.skipif(not HAS_SB3, reason="loading agents needs stable-baselines3 (the 'test' extra)")


class ReachedWork(Exception):
    """Raised by the stand-in of a command's work: the command got past its checks."""


def reached(*args, **kwargs):
    raise ReachedWork


def run_main(main, argv, capsys) -> tuple[object, str]:
    """(exit code, stderr) of a command's ``main(argv)``, whether it returns or argparse exits;
    ``"work"`` if it reached its (stubbed) work."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    except ReachedWork:
        code = "work"
    return code, capsys.readouterr().err


def child_env() -> dict[str, str]:
    """The environment of a child Python that imports unirider from where this process does
    (the checkout's ``envs/`` under ``PYTHONPATH=envs``, or the installed wheel: on a clean clone
    ``envs/unirider`` has no ``_core`` built into it) and ``tools`` from this checkout."""
    import unirider

    package = str(Path(unirider.__file__).resolve().parents[1])
    paths = [package, str(ROOT), os.environ.get("PYTHONPATH", "")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}


# --- 1. a shipped agent's normaliser, whichever way it is named -------------------------------------


@pytest.fixture
def hub_copy(tmp_path) -> Path:
    """A copy of the shipped agent ppo-ride: the folder the docs say to upload to the Hub."""
    from unirider.evaluation.agents import SHIPPED

    return Path(shutil.copytree(SHIPPED / "ppo-ride", tmp_path / "ppo-ride"))


def hub_model(folder: Path) -> Path:
    (model,) = folder.glob("*.zip")
    return model


def relist(folder: Path) -> None:
    """Rewrites the folder's manifest for its files as they are now (what a sender could do)."""
    import hashlib

    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.name != MANIFEST}
    (folder / MANIFEST).write_text(json.dumps({"format": 1, "hash": "sha256", "files": files}))


@needs_sb3
def test_a_hub_folder_loaded_by_its_zip_reads_its_normaliser(hub_copy):
    from unirider.evaluation.agents import load_policy

    by_zip, by_name = load_policy(str(hub_model(hub_copy))), load_policy("agent:ppo-ride")
    assert by_zip.meta["normalizer"] == str(hub_copy / "vec_normalize.pkl")
    obs = make_batch(8, "ride", seed=0, num_threads=1).obs
    np.testing.assert_array_equal(by_zip.act(obs), by_name.act(obs))


@needs_sb3
def test_a_tampered_hub_normaliser_is_refused_when_the_zip_is_named(hub_copy):
    from unirider.evaluation.agents import UntrustedAgentError, load_policy

    with open(hub_copy / "vec_normalize.pkl", "ab") as f:
        f.write(b"\0")
    with pytest.raises(UntrustedAgentError, match="vec_normalize.pkl does not match its sha256"):
        load_policy(str(hub_model(hub_copy)))


@needs_sb3
def test_a_run_that_trained_with_a_normaliser_is_refused_without_it(hub_copy, tmp_path, capsys):
    from unirider.evaluation.agents import load_policy

    (hub_copy / "vec_normalize.pkl").unlink()
    relist(hub_copy)
    for trust in (False, True):  # AgentLoadError, a ValueError
        with pytest.raises(ValueError, match="without its observation normaliser.*vecnormalize.pkl is missing"):
            load_policy(str(hub_model(hub_copy)), trust=trust)
    code, err = run_main(cli.main, ["--policy", str(hub_model(hub_copy)), "--episodes", "1",
                                    "--out", str(tmp_path / "r"), "--no-progress"], capsys)  # fmt: skip
    assert code == 2 and "without its observation normaliser" in err and not (tmp_path / "r").exists()
    # A run that trained without one rides on raw observations.
    config = json.loads((hub_copy / "config.json").read_text())
    (hub_copy / "config.json").write_text(json.dumps({**config, "normalize": False}))
    relist(hub_copy)
    assert load_policy(str(hub_model(hub_copy))).meta["normalizer"] is None


# --- 7. every failure to load a policy is one line naming the file ----------------------------------


@needs_sb3
def test_a_truncated_model_whose_manifest_matches_is_one_line_naming_it(hub_copy, tmp_path, capsys):
    from unirider.evaluation.agents import load_policy

    model = hub_model(hub_copy)
    model.write_bytes(model.read_bytes()[:100_000])
    relist(hub_copy)
    code, err = run_main(cli.main, ["--policy", str(model), "--episodes", "1", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1 and str(model) in err
    with pytest.raises(ValueError, match=f"cannot load the SB3 model {re.escape(str(model))}: AssertionError"):
        load_policy(str(model))  # AgentLoadError, a ValueError


@needs_sb3
def test_a_normaliser_that_is_no_vecnormalize_is_refused_naming_it(hub_copy):
    import pickle

    from unirider.evaluation.agents import load_policy

    (hub_copy / "vec_normalize.pkl").write_bytes(pickle.dumps({"not": "a normaliser"}))
    relist(hub_copy)
    with pytest.raises(ValueError, match="vec_normalize.pkl holds a dict, not an SB3 VecNormalize"):
        load_policy(str(hub_model(hub_copy)))


# --- 2. two runs on one --out -----------------------------------------------------------------------

#: A first evaluation that holds its --out until the file GATE appears (then runs as usual).
HELD_EVALUATION = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from unirider.evaluation import cli
    gate, out = Path(sys.argv[1]), sys.argv[2]
    real = cli.evaluate_policy
    def gated(*args, **kwargs):
        while not gate.exists():
            time.sleep(0.02)
        return real(*args, **kwargs)
    cli.evaluate_policy = gated
    sys.exit(cli.main(["--policy", "lqr", "--episodes", "2", "--out", out, "--no-progress"]))
    """
)


def wait_for(condition, seconds: float = 60.0) -> None:
    end = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.02)


def test_two_evaluations_on_one_out_at_once(tmp_path):
    out, gate = tmp_path / "X", tmp_path / "gate"
    first = subprocess.Popen(
        [sys.executable, "-c", HELD_EVALUATION, str(gate), str(out)],
        env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        # Until the first holds --out (its lock, or at least its staging folder, is there).
        wait_for(lambda: lock_path(out).exists() or any(tmp_path.glob("X.tmp-*")) or first.poll() is not None)
        second = subprocess.run(
            [sys.executable, "-m", "unirider.evaluation", "--policy", "zero", "--episodes", "2", "--out", str(out),
             "--no-progress"], env=child_env(), capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        gate.touch()
        stdout, stderr = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert second.returncode == 2, second.stderr
    assert f"--out {out} is in use by another run (pid {first.pid}" in second.stderr
    assert first.returncode == 0, stderr
    assert list(json.loads((out / "summary.json").read_text())) == ["lqr"]
    assert sorted(p.name for p in out.iterdir()) == [
        "episodes_lqr.csv",
        "evaluation.json",
        "summary.json",
        "summary.md",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X", "gate"]  # no lock, no staging folder left


@contextlib.contextmanager
def held_by_another(out: Path):
    """``out`` held by another thread (whose ``flock`` refuses this one's as another process's)."""
    taken, release = threading.Event(), threading.Event()

    def hold():
        with locked(out):
            taken.set()
            release.wait(60)

    holder = threading.Thread(target=hold)
    holder.start()
    assert taken.wait(10)
    try:
        yield
    finally:
        release.set()
        holder.join()


def out_commands(tmp_path: Path) -> dict:
    """(main, argv without --out, the work it must not reach) of every command that writes an --out."""
    evaluation = tmp_path / "evaluation"
    evaluation.mkdir()
    (evaluation / "summary.json").write_text("{}")
    return {
        "evaluation": (cli.main, ["--policy", "lqr", "--episodes", "1"], [(cli, "evaluate_policy")]),
        "push-curve": (cli.main, ["push-curve", "--policy", "zero", "--episodes", "1"], [(push_curve, "survivals")]),
        "suite": (
            cli.main,
            ["suite", "--policy", "zero", "--floor", "zero", "--reference", "lqr", "--task", "ride", "--default-body"],
            [(suite, "evaluate_policy"), (suite, "curve")],
        ),  # fmt: skip
        "ceiling": (
            cli.main,
            ["ceiling", "--task", "balance", "--reference", "lqr", "--episodes", "1", "--default-body"],
            [(ceiling, "compute")],
        ),  # fmt: skip
        "bodies grid": (
            bodies.main,
            ["grid", "--heights", "1.7", "1.7", "0", "--masses", "60", "60", "0"],
            [(bodies, "evaluate_grid")],
        ),  # fmt: skip
        "figures": (figures.main, ["--animation", "none"], [(figures, "record")]),
        "compare": (compare.main, [str(evaluation)], [(compare, "load_evaluation")]),
    }


@pytest.mark.parametrize(
    "command", ["evaluation", "push-curve", "suite", "ceiling", "bodies grid", "figures", "compare"]
)
def test_every_out_is_refused_while_another_run_holds_it(command, tmp_path, monkeypatch, capsys):
    main, argv, work = out_commands(tmp_path)[command]
    for module, name in work:
        monkeypatch.setattr(module, name, reached)
    out = tmp_path / "out"
    with held_by_another(out):
        quiet = [] if command in ("compare", "figures") else ["--no-progress"]
        code, err = run_main(main, [*argv, "--out", str(out), *quiet], capsys)
    assert code == 2 and "is in use by another run" in err, err
    assert not out.exists()


@pytest.mark.skipif(not HAS_SB3, reason="training needs stable-baselines3")
def test_a_training_run_folder_is_held_too(tmp_path, monkeypatch, capsys):
    from training import train as train_cli

    monkeypatch.setattr(train_cli, "train_into", reached)
    out = tmp_path / "run"
    with held_by_another(out):
        code, err = run_main(train_cli.main, ["--timesteps", "64", "--out", str(out), "--no-progress"], capsys)
    assert code == 2 and "in use by another run" in err, err


@pytest.mark.skipif(importlib.util.find_spec("minari") is None, reason="datasets need minari (the 'test' extra)")
def test_a_dataset_folder_is_held_too(tmp_path, monkeypatch, capsys):
    from unirider.evaluation import datasets

    monkeypatch.setattr(datasets.Recorder, "record", reached)
    out = tmp_path / "data"
    with held_by_another(out):
        code, err = run_main(cli.main, ["dataset", "--policy", "lqr", "--episodes", "1", "--out", str(out)], capsys)
    assert code == 2 and "in use by another run" in err, err


# --- 8. output folders keep the umask ----------------------------------------------------------------


@contextlib.contextmanager
def umask(mask: int):
    previous = os.umask(mask)
    try:
        yield
    finally:
        os.umask(previous)


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_output_folders_are_created_with_the_umask(tmp_path, mask):
    expected = 0o777 & ~mask
    with umask(mask):
        write_files(tmp_path / "files", {"summary.json": "{}\n"}, False, ("summary.json",))
        with staged_run(tmp_path / "run", overwrite=False) as work:
            (work / "model.zip").write_text("m")
        with staged_run(tmp_path / "run", overwrite=True) as work:  # replaced through an aside folder
            (work / "model.zip").write_text("n")
    for folder in ("files", "run"):
        assert stat.S_IMODE((tmp_path / folder).stat().st_mode) == expected, folder
    assert stat.S_IMODE((tmp_path / "files" / "summary.json").stat().st_mode) == 0o666 & ~mask


# --- 3. one subcommand table for python -m unirider.evaluation and unirider-evaluate -------------------

SUBCOMMAND_QUOTE = re.compile(r"(?:python3? -m unirider\.evaluation|unirider-evaluate) (?P<name>[a-z][a-z-]*)\b")


def documented_subcommands() -> set[str]:
    texts = [
        p.read_text(encoding="utf-8") for p in [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *ROOT.glob("docs/*.md")]
    ]
    return {m.group("name") for text in texts for m in SUBCOMMAND_QUOTE.finditer(text)}


CONSOLE_SCRIPT = Path(sys.executable).parent / "unirider-evaluate"

#: A run of each subcommand small enough for a test (the dataset's needs minari).
SMALL_RUNS = {
    "push-curve": ["--policy", "zero", "--episodes", "1", "--impulses", "0,5"],
    "suite": [
        "--policy",
        "zero",
        "--floor",
        "zero",
        "--reference",
        "lqr",
        "--task",
        "balance",
        "--episodes",
        "1",
        "--curve-episodes",
        "1",
        "--impulses",
        "0",
        "--default-body",
    ],  # fmt: skip
    "dataset": ["--policy", "lqr", "--task", "balance", "--episodes", "1"],
    "ceiling": ["--task", "balance", "--reference", "lqr", "--episodes", "1", "--default-body"],
}


@pytest.mark.skipif(
    not CONSOLE_SCRIPT.exists(), reason=f"no console script at {CONSOLE_SCRIPT} (pip install the package)"
)
def test_every_documented_subcommand_runs_through_the_console_script(tmp_path):
    documented = documented_subcommands()
    assert documented == set(cli.SUBCOMMANDS), f"documented {sorted(documented)}, dispatched {sorted(cli.SUBCOMMANDS)}"

    def script(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [str(CONSOLE_SCRIPT), *args], env=child_env(), capture_output=True, text=True, timeout=300
        )

    top = script("--help")
    assert top.returncode == 0 and all(f"  {name}  " in top.stdout for name in cli.SUBCOMMANDS), top.stdout
    for name in sorted(cli.SUBCOMMANDS):
        shown = script(name, "--help")
        assert shown.returncode == 0 and f"usage: unirider-evaluate {name}" in shown.stdout, shown.stdout + shown.stderr
        if name == "dataset" and importlib.util.find_spec("minari") is None:
            continue
        ran = script(name, *SMALL_RUNS[name], "--out", str(tmp_path / name), "--no-progress")
        assert ran.returncode == 0, f"unirider-evaluate {name}: {ran.stderr[-1500:]}"
        assert any((tmp_path / name).iterdir())


# --- 4, 10. cross-field rules only where they apply, and settings that would do nothing --------------


def test_a_config_without_pushes_is_not_refused_for_a_push_field():
    assert make_batch(1, "ride", config={"control_period": 0.04}).config["control_period"] == 0.04
    with pytest.raises(ValueError, match="push_duration = 0.1 s must be a whole multiple of control_period = 0.04"):
        make_batch(1, "push", config={"control_period": 0.04})
    # Nor for a planner field without the planner.
    assert make_batch(1, "ride", config={"mpc_horizon": 2}).config["mpc_horizon"] == 2
    with pytest.raises(ValueError, match="knots = 4 must be 1 to horizon = 2"):
        make_batch(1, "ride", config={"mpc_horizon": 2, "controller": "mpc"})


@pytest.mark.parametrize(
    ("task", "config", "message"),
    [
        (
            "push",
            {"time_limit": 0.5},
            r"push_start = 1 s must be before time_limit = 0.5 s: no episode would be pushed",
        ),
        ("ride", {"push_impulse_max": 10.0, "push_start": 10.0}, r"push_start = 10 s must be before time_limit = 10 s"),
        ("track", {"speed_min": 1.0, "speed_max": 1.0}, r'speed_profile = "both" .* one speed \(speed_min = speed_max'),
        (
            "ride",
            {"speed_step": 0.3},
            r"speed_step = 0.3 must divide .* would end at 1.4 m/s, never reaching speed_max",
        ),
    ],
)
def test_settings_that_would_do_nothing_are_refused_by_name(task, config, message):
    with pytest.raises(ValueError, match=message):
        make_batch(1, task, config=config)


# --- 5. unirider-bodies grid ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--heights", "2.0", "1.5", "0.1"], "argument --heights: LO = 2 must be <= HI = 1.5"),
        (["--heights", "1.5", "2.0", "0"], "argument --heights: STEP = 0 must be > 0"),
        (["--masses", "nan", "60", "10"], "argument --masses: LO = nan must be a finite number"),
        (["--masses", "20", "150", "-5"], "argument --masses: STEP = -5 must be > 0"),
        (["--masses", "20", "150", "0.001"], "argument --masses: 20 to 150 in steps of 0.001 is 130001 values"),
        (["--heights", "1.0", "1.2", "0.1"], "the body 1 m, 25 kg of --heights and --masses"),
    ],
)
def test_a_bad_grid_is_refused_naming_its_flag_before_any_work(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bodies, "evaluate_grid", reached)
    code, err = run_main(bodies.main, ["grid", *args, "--out", str(tmp_path / "g"), "--no-progress"], capsys)
    assert code == 2 and message in err, err
    assert not (tmp_path / "g").exists()


# --- 6. unirider-figures ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seconds", "-1"], "argument --seconds: must be a finite number > 0, got -1"),
        (["--seconds", "0"], "argument --seconds: must be a finite number > 0"),
        (["--seconds", "nan"], "argument --seconds: must be a finite number > 0"),
        (["--fps", "0"], "argument --fps: must be >= 1, got 0"),
        (["--fps", "101"], "argument --fps: must be <= 100, got 101"),
        (["--fps", "2.5"], "argument --fps: expected an integer"),
    ],
)
def test_bad_figure_settings_are_refused_up_front(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(figures, "record", reached)
    code, err = run_main(figures.main, [*args, "--out", str(tmp_path / "f"), "--animation", "gif"], capsys)
    assert code == 2 and message in err, err
    for seconds, fps in ((-1.0, 25), (math.inf, 25), (None, 0), (None, True)):
        with pytest.raises(ValueError, match="seconds = |fps = "):
            figures.make_figures("zero", out=tmp_path / "f", seconds=seconds, fps=fps)


# --- 9. errors that name the option and its bound ------------------------------------------------------


@pytest.mark.parametrize("option", ["pedal_min", "saddle_min"])
def test_an_orbit_margin_beyond_the_riders_weight_names_the_option_and_the_bound(option):
    with pytest.raises(
        ValueError, match=rf"{option} = 1000000000 N must be below the weight of rider and unicycle, W = 627.3 N"
    ):
        _core.orbit(15.0, **{option: 1e9})


def test_a_huge_speed_names_the_field_and_its_bound_in_a_short_message():
    with pytest.raises(ValueError, match=r"speed_m(in|ax) = 1e\+300 must be a finite number in \[-20, 20\] m/s") as e:
        make_batch(1, "ride", config={"speed_min": 1e300, "speed_max": 1e300})
    assert len(str(e.value)) < 120
    with pytest.raises(ValueError) as e:  # the trim solver's own message keeps ω short
        _core.trim(1e300, 0.0)
    assert len(str(e.value)) < 200, str(e.value)


# --- 11. push-curve checks every argument before any work; booleans are not numbers --------------------


def test_push_curve_refuses_an_impulse_before_any_episode_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(push_curve, "survivals", reached)
    code, err = run_main(cli.main, ["push-curve", "--impulses", "0,5000", "--out", str(tmp_path / "c")], capsys)
    assert code == 2 and "argument --impulses: 5000 N·s must lie in [0, 1000] N·s" in err, err
    with pytest.raises(ValueError, match=r"impulses: 5000 N·s must lie in \[0, 1000\]"):
        push_curve.push_curve(["zero"], 1, impulses=[0.0, 5000.0])
    # A setting that only a push breaks is refused before the unpushed point runs.
    with pytest.raises(ValueError, match="the push curve at 5 N·s: .*push_duration = 0.015 s"):
        push_curve.push_curve(["zero"], 1, impulses=[0.0, 5.0], config={"push_duration": 0.015})
    # As is a policy whose in-batch controller the configuration refuses.
    with pytest.raises(ValueError, match="trim_lqr.*control_period"):
        push_curve.push_curve(["lqr"], 1, impulses=[0.0], config={"control_period": 0.02, "push_duration": 0.1})
    assert not (tmp_path / "c").exists()


def test_an_evaluation_refuses_a_later_policys_configuration_before_any_episode(monkeypatch):
    monkeypatch.setattr(cli, "evaluate_policy", reached)
    with pytest.raises(ValueError, match="trim_lqr.*control_period"):
        cli.evaluate(["zero", "lqr"], episodes=1, out=None, config={"control_period": 0.02}, progress=False)


@pytest.mark.parametrize(
    "call",
    [
        lambda: _core.orbit(True),
        lambda: _core.orbit(np.True_),
        lambda: _core.orbit(15.0, pedal_min=True),
        lambda: _core.orbit(15.0, substeps=True),
        lambda: _core.OrbitLQR(True),
        lambda: _core.trim(True, 0.0),
        lambda: _core.trim_table(True),
        lambda: _core.TrimLQR(True),
        lambda: _core.SplitLQR(np.True_),
        lambda: _core.MPC(True),
        lambda: _core.MPC(4.0, sigma=True),
    ],
    ids=[
        "orbit",
        "orbit-np",
        "orbit-pedal_min",
        "orbit-substeps",
        "OrbitLQR",
        "trim",
        "trim_table",
        "TrimLQR",
        "SplitLQR",
        "MPC",
        "MPC-sigma",
    ],  # fmt: skip
)
def test_booleans_are_not_numbers_in_the_control_functions(call):
    with pytest.raises(ValueError, match="not a boolean|must be an int, got bool"):
        call()


# --- 12. cruise over bodies ---------------------------------------------------------------------------


def test_a_start_orbit_that_meets_its_margins_and_closes_to_nanoradians_starts_episodes():
    # The 1.60 m, 65 kg rider's orbit at 5 m/s: the solver's iterations run to their cap with
    # every margin met, a few 1e-9 from closing (the orbit LQR's tolerance is 1e-9).
    b = make_batch(
        1, "cruise", seed=0, config={"bodies": {"height": 1.6, "mass": 65}, "speed_min": 5.0, "speed_max": 5.0}
    )
    b.reset(seed=0)
    assert b.info[0][list(b.info_names).index("height")] == pytest.approx(1.6)
    model = unirider.Model.from_body(1.6, 65.0)
    o = _core.orbit(5.0 / model.params["r_w"], model)  # cached: the batch solved it
    assert o["margins_met"] and not o["feasible"] and 1e-9 < o["max_defect"] < 1e-6 and o["iterations"] == 150


# --- rendering after close(), and the renderer's sizes -------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"width": 0},
        {"height": -1},
        {"width": 2.5},
        {"width": True},
        {"height": 10_000},
        {"supersample": 0},
        {"fps": 0},
        {"fps": math.nan},
        {"fps": True},
    ],  # fmt: skip
)
def test_the_renderer_refuses_sizes_below_one_pixel_and_bad_rates(kwargs):
    from unirider.render import Renderer

    with pytest.raises(ValueError, match=f"{next(iter(kwargs))} = "):
        Renderer(unirider.Model(), **kwargs)


def test_step_reset_and_render_after_close_work_as_in_gymnasiums_envs():
    import gymnasium as gym

    env = gym.make(unirider.ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (480, 480, 3)
    env.close()
    env.step(env.action_space.sample())
    env.reset(seed=1)
    assert env.render().shape == (480, 480, 3)
    env.close()
    env.close()
    venv = gym.make_vec(unirider.ENV_ID, 2, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    venv.reset(seed=0)
    venv.close()
    venv.step(venv.action_space.sample())
    assert len(venv.render()) == 2


# --- the lock itself -----------------------------------------------------------------------------------


def test_the_lock_nests_on_one_thread_and_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    with claim_out(out, False, ("a.json",)):
        assert lock_path(out).read_text().startswith(f"pid {os.getpid()} ")
        write_files(out, {"a.json": "{}"}, False, ("a.json",))  # takes the same lock again
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with pytest.raises(FileExistsError, match="already holds"):
        with claim_out(out, False, ("a.json",)):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_lock_left_by_a_killed_run_does_not_hold_the_out(tmp_path):
    out = tmp_path / "out"
    code = (
        "import sys, time; from unirider.evaluation.outputs import locked\n"
        "with locked(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code, str(out)], env=child_env(), stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutInUseError, match=f"pid {holder.pid} "):
            with locked(out):
                pass
    finally:
        holder.kill()
        holder.wait()
    assert lock_path(out).exists()  # killed before it could remove it
    with locked(out):
        assert lock_path(out).read_text().startswith(f"pid {os.getpid()} ")
    assert not lock_path(out).exists()
