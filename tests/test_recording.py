"""Rerun recordings of evaluations (issue 32, item 1), read back as a person would: the
evaluation's command line writes one, Rerun's own reader (``rerun.chunk.RrdReader``) opens it,
and its entities, rows and values are those of the evaluation's episode CSV and of the info
rows the environment returns; the output rules hold (no overwrite without ``--overwrite``,
nothing at the name until the run completes, an interrupted run's finished episodes readable)."""

from __future__ import annotations

import csv
import gc
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
import weakref
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun", reason="the extra viewer (rerun-sdk) is not installed")
pa = pytest.importorskip("pyarrow")

import unirider  # noqa: E402
from unirider.evaluation import cli, recording, suite  # noqa: E402
from unirider.evaluation.policies import baseline  # noqa: E402
from unirider.evaluation.rollouts import INFO, run_episodes  # noqa: E402
from unirider.evaluation.streams import TEST_SEED  # noqa: E402
from unirider.render import rider_figure  # noqa: E402
from unirider.viewer import view  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"time_limit": 1.0}  # 100 control steps an episode
SCENE = ("wheel", "crank", "seat_post", "saddle", "hip", "leg_L", "leg_R", "body", "ground", "rim", "ground_line",
         "forces/pedals", "forces/saddle", "forces/push", "mbp", "cp")  # fmt: skip


def read(path: Path) -> tuple[dict[str, pa.Table], dict[str, dict[str, list]], int]:
    """(entity → its temporal rows sorted by time, entity → its static components, blueprints)."""
    reader = rr.chunk.RrdReader(path)
    temporal: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    static: dict[str, dict[str, list]] = defaultdict(dict)
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        if chunk.is_static:
            static[chunk.entity_path].update({n: batch.column(n).to_pylist() for n in batch.schema.names if ":" in n})
        else:
            temporal[chunk.entity_path].append(batch)
    tables = {
        path: pa.concat_tables([pa.Table.from_batches([b]) for b in batches], promote_options="default").sort_by("time")
        for path, batches in temporal.items()
    }
    return tables, static, len(reader.blueprints())


def seconds(table: pa.Table) -> np.ndarray:
    return table.column("time").cast(pa.int64()).to_numpy() / 1e9


def values(table: pa.Table, component: str) -> np.ndarray:
    return np.array(table.column(component).to_pylist(), dtype=np.float64)


def csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def rides(tmp_path_factory) -> Path:
    """The issue's command (time limit cut to 1 s): lqr and mpc, 2 episodes, --rerun."""
    where = tmp_path_factory.mktemp("rides")
    code = cli.main(
        ["--policy", "lqr", "--policy", "mpc", "--episodes", "2", "--rerun", str(where / "rides.rrd"),
         "--out", str(where / "out"), "--config", '{"time_limit": 1.0}', "--no-progress"]
    )  # fmt: skip
    assert code == 0
    return where


def test_the_recording_holds_every_episode_of_every_policy_one_row_per_step(rides):
    tables, static, blueprints = read(rides / "rides.rrd")
    assert blueprints == 1, "the recording opens arranged: its blueprint is in the file"
    for policy in ("lqr", "mpc"):
        for row in csv_rows(rides / "out" / f"episodes_{policy}.csv"):
            base = f"/ride/episode_{int(row['episode']):04d}/{policy}"
            steps = round(float(row["length_s"]) / 0.01)
            assert steps > 0
            for part in SCENE:
                assert f"{base}/scene/{part}" in tables or f"{base}/scene/{part}" in static, f"{base}/scene/{part}"
            for name in recording.PLOTS:
                table = tables[f"{base}/plots/{name}"]
                rows = steps if name == "reward" else steps + 1  # the reset, then every step
                assert table.num_rows == rows, (name, table.num_rows, rows)
                first = 1 if name == "reward" else 0
                assert np.allclose(seconds(table), np.arange(first, steps + 1) * 0.01, atol=1e-9)
                names = static[f"{base}/plots/{name}"]["SeriesLines:names"][0]
                assert names == [f"{policy} {c}" for c in recording.PLOTS[name][1]]
            assert tables[f"{base}/scene/leg_L"].num_rows == steps + 1
            events = tables[f"{base}/events"].column("TextLog:text").to_pylist()
            assert any(("rode to the time limit" in e[0]) or ("fell" in e[0]) for e in events)


def test_the_recorded_values_are_the_csvs_and_the_environments(rides):
    tables, _, _ = read(rides / "rides.rrd")
    model = unirider.Model()
    r_w = model.params["r_w"]
    for policy in ("lqr", "mpc"):
        episodes = run_episodes(baseline(policy), "ride", 2, TEST_SEED, config=SHORT)
        for row, ep in zip(csv_rows(rides / "out" / f"episodes_{policy}.csv"), episodes, strict=True):
            base = f"/ride/episode_{ep.index:04d}/{policy}"

            def plot(name, base=base):
                return values(tables[f"{base}/plots/{name}"], "Scalars:scalars")

            def info(*names, ep=ep):
                return ep.info[:, [INFO[n] for n in names]]

            # The per-step values are the info rows the environment returned, exactly.
            np.testing.assert_array_equal(plot("torque_applied"), info("tau_b", "tau_tL", "tau_tR"))
            np.testing.assert_array_equal(plot("torque_commanded"), info("tau_cmd_b", "tau_cmd_tL", "tau_cmd_tR"))
            np.testing.assert_array_equal(plot("pedal_forces"), info("pedal_force_L", "pedal_force_R"))
            np.testing.assert_array_equal(plot("saddle_force"), info("f_saddle", "f_saddle_t"))
            np.testing.assert_array_equal(plot("speed")[:, 0], ep.col("speed"))
            np.testing.assert_array_equal(plot("speed")[:, 1], ep.col("omega_ref") * r_w)
            np.testing.assert_array_equal(plot("reward")[:, 0], ep.rewards)
            np.testing.assert_array_equal(plot("mbp_minus_cp")[:, 0], ep.col("mbp") - ep.col("cp"))
            # And they agree with the evaluation's episode CSV.
            assert plot("reward")[:, 0].sum() == pytest.approx(float(row["return"]), rel=1e-9, abs=1e-9)
            assert np.abs(plot("torque_applied")[1:, 0]).max() == pytest.approx(float(row["peak_abs_tau_b"]), rel=1e-9)
            assert plot("saddle_force")[:, 0].min() == pytest.approx(float(row["min_f_saddle"]), rel=1e-9)
            assert plot("pedal_forces").min() == pytest.approx(float(row["min_pedal_force"]), rel=1e-9)
            assert plot("speed")[0, 1] == pytest.approx(float(row["omega_ref"]) * r_w, rel=1e-12)
            assert (len(plot("reward")) == round(float(row["length_s"]) / 0.01)) and row["survived"] in (
                "True",
                "False",
            )
            # The scene is the renderer's figure of the recorded state (x from the axle, y down).
            legs = tables[f"{base}/scene/leg_L"].column("LineStrips2D:strips").to_pylist()
            for k in (0, len(legs) // 2, len(legs) - 1):
                fig = rider_figure(model, ep.states[k, :4], ep.col("cp")[k], ep.col("mbp")[k])
                expected = fig.leg(0) - [fig.wheel[0], 0.0]
                expected[:, 1] *= -1
                np.testing.assert_allclose(np.array(legs[k][0]), expected, atol=1e-6)


def test_an_earlier_recording_is_kept_unless_overwrite(tmp_path):
    target = tmp_path / "rides.rrd"
    target.write_bytes(b"an earlier recording")
    args = ["--policy", "zero", "--episodes", "1", "--rerun", str(target), "--out", str(tmp_path / "out"),
            "--config", '{"time_limit": 0.1}', "--no-progress"]  # fmt: skip
    assert cli.main(args) == 2
    assert target.read_bytes() == b"an earlier recording" and not (tmp_path / "out").exists()
    assert cli.main([*args, "--overwrite"]) == 0
    assert read(target)[0], "the recording replaced the earlier file"
    assert not list(tmp_path.glob("*.partial-*")), "the partial file became the recording"
    for bad in ("rides.mp4", "folder.rrd"):
        (tmp_path / "folder.rrd").mkdir(exist_ok=True)
        assert cli.main([*args[:5], str(tmp_path / bad), *args[6:], "--overwrite"]) == 2


#: A child evaluating the LQR, then a policy that never acts; the test interrupts it.
STUCK = """
import sys, time
import numpy as np
from unirider.evaluation.cli import evaluate
from unirider.evaluation.policies import Policy, baseline

def stuck(obs):
    print("stuck", flush=True)
    time.sleep(600)
    return np.zeros((len(obs), 3))

evaluate([baseline("lqr"), Policy("stuck", None, stuck)], episodes=2, out=sys.argv[2], config={"time_limit": 0.5},
         progress=False, quiet=True, rerun=sys.argv[1], overwrite=True)
"""


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "killed"])
@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # a killed writer never closes its file
def test_an_interrupted_run_leaves_its_finished_episodes_readable(tmp_path, how):
    target = tmp_path / "rides.rrd"
    target.write_bytes(b"an earlier recording")
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(STUCK), str(target), str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "RUST_BACKTRACE": "0"},
    )  # fmt: skip
    try:
        assert child.stdout.readline().strip() == "stuck", child.stderr.read()
        time.sleep(0.3)
        child.send_signal(how)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    # The run was to replace the earlier recording once complete: interrupted, it leaves it as it
    # was, and the partial file beside it holds the LQR's episodes, readable.
    assert target.read_bytes() == b"an earlier recording"
    partial = list(tmp_path.glob("rides.partial-*.rrd"))
    assert len(partial) == 1, list(tmp_path.iterdir())
    if how == signal.SIGINT:
        assert str(partial[0]) in err and "2 finished episodes" in err, err
    tables, _, _ = read(partial[0])
    for index in (0, 1):
        assert tables[f"/ride/episode_{index:04d}/lqr/plots/speed"].num_rows == 51
    assert not any("/stuck/" in path for path in tables)


def test_each_episode_goes_to_disk_as_it_is_recorded_and_none_is_kept(tmp_path):
    """Memory cannot grow with the episodes: the recorder writes each recorded episode to the
    file before it returns and keeps no episode it is handed, recorded or not."""
    episodes = run_episodes(baseline("lqr"), "balance", 4, TEST_SEED, config={"time_limit": 0.3})
    alive = [weakref.ref(ep) for ep in episodes]
    model = unirider.Model()
    with recording.EpisodeRecording(tmp_path / "r.rrd", ["lqr"], range(2), ["balance"]) as rec:
        start = rec.partial.stat().st_size
        sizes = []
        for ep in episodes:
            rec.add(ep, model)
            sizes.append(rec.partial.stat().st_size)
        del episodes, ep
        gc.collect()
        assert [ref() for ref in alive] == [None] * 4
    assert start < sizes[0] < sizes[1] == sizes[2] == sizes[3], (start, sizes)
    tables, _, _ = read(tmp_path / "r.rrd")
    assert sorted({p.split("/")[2] for p in tables}) == ["episode_0000", "episode_0001"]


def test_the_suite_records_every_task(tmp_path):
    target = tmp_path / "suite.rrd"
    suite.suite(["lqr"], episodes=1, out=None, references=["zero"], curve_episodes=1, impulses=[0.0],
                tasks=("balance",), bodies=None, quiet=True, rerun=target, rerun_episodes=1)  # fmt: skip
    tables, _, _ = read(target)
    for policy in ("lqr", "zero"):
        assert f"/balance/episode_0000/{policy}/plots/speed" in tables
    assert not any("episode_0001" in path for path in tables)


def test_without_the_sdk_the_flag_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)
    code = cli.main(["--policy", "zero", "--episodes", "1", "--rerun", str(tmp_path / "x.rrd"), "--out", str(tmp_path)])
    assert code == 2 and "unirider[viewer]" in capsys.readouterr().err


def test_the_console_scripts_and_the_extra_are_declared():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    scripts = project["scripts"]
    assert scripts["unirider-view"] == "unirider.viewer.view:main"
    assert scripts["unirider-live"] == "unirider.viewer.live:main"
    extras = project["optional-dependencies"]
    for name in ("rerun-sdk", "viser"):
        assert any(d.startswith(name) for d in extras["viewer"]) and any(d.startswith(name) for d in extras["test"])
    assert any(d.startswith("selenium") for d in extras["test"])


def test_unirider_view_opens_only_recordings_and_serves_on_this_machine(rides, tmp_path, capsys):
    assert view.main([str(tmp_path / "none.rrd")]) == 2
    (tmp_path / "text.rrd").write_text("not a recording")
    assert view.main([str(tmp_path / "text.rrd")]) == 2
    assert "not a Rerun recording" in capsys.readouterr().err
    path = view.check_recording(rides / "rides.rrd")
    command = view.viewer_command(path, web=True)
    assert command[:4] == [sys.executable, "-m", "rerun", str(path)]
    assert command[command.index("--bind") + 1] == "127.0.0.1" and "--web-viewer" in command
    assert "--web-viewer" not in view.viewer_command(path)
